"""A sequential reference RMPC look-ahead: NumPy RMPflow and C MuJoCo ``mj_step`` in Python loops.

This is the look-ahead the way the paper's PyTorch-and-Bullet code runs it: one sample after
another, one control step after another, the RMPflow field evaluated leaf by leaf on small
arrays in Python, and the simulator stepped once per physics step. It is the baseline of
``ratio_vs_reference`` in :mod:`rmpc_jax.bench.throughput`; it is not used by any planner.

:func:`rmp_accel` is a float64 NumPy port of the current :func:`rmpc_jax.rmp.rmp_accel`: the
box-aware robot footprint (:func:`robot_footprint`), footprint-to-footprint clearances
(``rmp.footprint_distance``, a soft max of two one-way bounds built from
:func:`support_distance`), :func:`ray_distance` for the pre-push point, the detour push
direction (:func:`push_direction`, which also returns the turn ``psi``), the fixed-face
snapping of the flat pusher (:func:`snap_direction`) and the off-centre push
(``push_offset``); same leaves, same gates, weights read by name from
:data:`rmpc_jax.rmp.WEIGHT_NAMES` and every constant read from the field's public tuning
constants (:mod:`rmpc_jax.rmp.tuning`).

The derivatives the JAX version gets from ``jax.value_and_grad`` / ``jax.jvp`` are written out
analytically (no finite differences): :func:`sdf_hess` gives the signed distance of a rounded
box with its gradient and Hessian, and :func:`pair_jet` combines two of them through the soft
max (``grad = s_a g_a + s_b g_b``, ``Hess = s_a H_a + s_b H_b + s_a s_b (g_a - g_b)(g_a -
g_b)^T / T`` with the softmax weights ``s``), holding the normals inside the support distances
constant as the JAX version's ``stop_gradient`` does. Against float32 JAX ``rmp_accel``
(same float32-rounded inputs) it agrees to 2.0e-5 m/s^2 (max abs error; median 2.6e-7) over
the 260 random states of ``tests/test_reference.py`` (M = 5 and M = 0; the flat pusher at its
own or a random yaw, and disc robots; box, disc, stadium and rounded-box targets and
obstacles; robot far, pushing in contact, near or overlapping objects; detour and straight
pushes), where accelerations are O(1) m/s^2 (up to ~6). :func:`lookahead` gives it the
pusher's box footprint (``robot_half``, ``robot_yaw``), as ``rmpc_jax.planners`` does.
Tie cases of the signed distance (a point exactly on a box diagonal or at a centre), where
JAX averages the tied normals, are not reproduced; nor is float32 rounding at the field's
few discontinuities (the detour's side flip, the orbit's split line in front of the target).

Shapes: M obstacles, W weights, K samples, H horizon, N = M + 1 objects (target first).

Modules: ``geometry`` (signed distances and jets), ``field`` (the leaves and
:func:`rmp_accel`), ``lookahead``.
"""

from rmpc_jax.reference.field import (
    distance_avoidance,
    goal_attractor,
    push_direction,
    rmp_accel,
    snap_direction,
    solve_metric,
)
from rmpc_jax.reference.geometry import (
    pair_jet,
    ray_distance,
    robot_footprint,
    sdf_hess,
    soft_normalize,
    support_distance,
)
from rmpc_jax.reference.lookahead import lookahead

__all__ = [
    "soft_normalize",
    "sdf_hess",
    "support_distance",
    "ray_distance",
    "robot_footprint",
    "pair_jet",
    "goal_attractor",
    "distance_avoidance",
    "solve_metric",
    "push_direction",
    "snap_direction",
    "rmp_accel",
    "lookahead",
]
