"""Host-side setup: a validated scene to C MuJoCo, MJX and the traced arrays, once per scene.

Like MJX's ``io.py``, everything that builds a ``mujoco.MjModel`` or calls
``mjx.put_model`` lives here, and features MJX cannot handle raise ``ValueError`` here, at
setup, never inside a trace.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import mujoco
import numpy as np

from rmpc_jax import mjx_import
from rmpc_jax.constants import IMPLS
from rmpc_jax.mjx_import import mjx
from rmpc_jax.scene.arrays import LS_ITERATIONS, SOLVER_ITERATIONS, SceneArrays
from rmpc_jax.scene.mjcf import initial_qpos, scene_mjcf
from rmpc_jax.scene.schema import Scene


@dataclasses.dataclass(frozen=True)
class CompiledScene:
    """A scene compiled for C MuJoCo and MJX. Host-side object (not a pytree).

    Attributes:
      scene: the source scene.
      mj_model: C MuJoCo model of the planar scene.
      mjx_model: the same model on device.
      mjx_data: initial MJX data (qpos = the scene's poses).
      plan_model: the look-ahead's MJX model when it differs from ``mjx_model`` (with
        ``compile_scene(prune_obstacle_pairs=True)``: no obstacle-obstacle contact pairs;
        with ``plan_solver``: its solver settings), else None.
      plan_data: its initial MJX data, or None.
      plan_mj_model: the C MuJoCo model of ``plan_model``, or None.
      impl: the MJX physics implementation of the MJX models (:data:`IMPLS`).
      table_friction: the planar models' table friction (:data:`rmpc_jax.scene.mjcf.TABLE_FRICTIONS`).
      plan_solver: the planning model's solver settings where they are not the model's own
        (:class:`PlanSolver`), else None.
      arrays: per-scene arrays (:class:`SceneArrays`).
      order: scene object index of each compiled object slot (slot 0 is the target).
      robot_qpos: (nr,) qpos addresses of the robot's joints.
      object_qpos: (N, 3) qpos addresses ``(x, y, yaw)`` of each object.
      template: :meth:`Scene.template_key`.
    """

    scene: Scene
    mj_model: Any
    mjx_model: Any
    mjx_data: Any
    arrays: SceneArrays
    order: tuple[int, ...]
    robot_qpos: np.ndarray
    object_qpos: np.ndarray
    template: tuple
    plan_model: Any = None
    plan_data: Any = None
    plan_mj_model: Any = None
    impl: str = "jax"
    table_friction: str = "axes"
    plan_solver: Any = None

    @property
    def lookahead_mj_model(self):
        """The C MuJoCo model of the look-ahead: ``plan_mj_model`` if set, else ``mj_model``."""
        return self.mj_model if self.plan_mj_model is None else self.plan_mj_model

    @property
    def num_objects(self) -> int:
        """N, the number of objects."""
        return len(self.order)

    @property
    def robot(self):
        """The robot-kind class."""
        return self.scene.robot.kind_cls()

    @property
    def robot_params(self):
        """The robot's parameter dataclass."""
        return self.scene.robot.resolved_params()

    def qpos0(self) -> np.ndarray:
        """Initial qpos (nq,) of the scene: robot, then objects in compiled order."""
        return initial_qpos(self.scene, "planar")

    def new_data(self):
        """A fresh ``mujoco.MjData`` of ``mj_model`` at the scene's initial state."""
        d = mujoco.MjData(self.mj_model)
        d.qpos[:] = self.qpos0()
        mujoco.mj_forward(self.mj_model, d)
        return d


def scene_arrays(scene: Scene) -> SceneArrays:
    """The traced per-scene arrays of ``scene`` in compiled order."""
    order = scene.compiled_order()
    fps = [scene.objects[i].footprint for i in order]
    rk = scene.robot.kind_cls()
    return SceneArrays(
        goal=jnp.array([scene.goal.x, scene.goal.y], jnp.float32),
        tolerance=jnp.float32(scene.goal.tolerance),
        shapes=jnp.array([fp.rmp_shape for fp in fps], jnp.float32),
        radii=jnp.array([fp.radius for fp in fps], jnp.float32),
        robot_radius=jnp.float32(rk.radius(scene.robot.resolved_params())),
        robot_half=jnp.array(rk.half_extents(scene.robot.resolved_params()), jnp.float32),
        robot_yaw=jnp.float32(scene.robot.yaw),
    )


SOLVER_TOLERANCE = 1e-8  # the planar model's solver tolerance: MuJoCo's default, as built


@dataclasses.dataclass(frozen=True)
class PlanSolver:
    """Constraint-solver settings of the planning model (the look-ahead's, never the world's).

    ``compile_scene(plan_solver=...)`` builds the look-ahead's model with them
    (``CompiledScene.plan_model``, ``plan_mj_model``); both look-ahead back ends read them
    from there: MJX keeps ``iterations`` and ``ls_iterations`` as static model fields and
    ``tolerance`` as a traced one, and the C look-ahead steps a copy of ``plan_mj_model``
    (its static options checked against the traced model's, :mod:`rmpc_jax.physics.c`)
    with the traced tolerance. The default is the planar model as built
    (:mod:`rmpc_jax.scene.arrays`).

    Attributes:
      iterations: Newton iterations at most (``opt.iterations``, >= 1).
      ls_iterations: line-search iterations at most (``opt.ls_iterations``, >= 1).
      tolerance: the solver's early-termination tolerance (``opt.tolerance``, >= 0).
      refsafe: MuJoCo's ``refsafe`` (True, as built): a contact's time constant is kept at
        two timesteps or more. False (``<flag refsafe="disable"/>``) keeps the contacts'
        solref time constant (0.04 s, two of the world's 0.02 s steps) when the look-ahead
        steps a longer timestep (``lookahead_substeps`` < 5) instead of softening them; at
        the world's timestep it changes nothing.
    """

    iterations: int = SOLVER_ITERATIONS
    ls_iterations: int = LS_ITERATIONS
    tolerance: float = SOLVER_TOLERANCE
    refsafe: bool = True

    def __post_init__(self):
        for name in ("iterations", "ls_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"plan_solver.{name}: must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        t = self.tolerance
        if (isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating))
                or not 0.0 <= float(t) < float("inf")):  # fmt: skip
            raise ValueError(f"plan_solver.tolerance: must be a finite number >= 0, got {t!r}")
        object.__setattr__(self, "tolerance", float(t))
        if not isinstance(self.refsafe, (bool, np.bool_)):
            raise ValueError(f"plan_solver.refsafe: must be True or False, got {self.refsafe!r}")
        object.__setattr__(self, "refsafe", bool(self.refsafe))

    @property
    def as_built(self) -> bool:
        """Whether these are the planar model's own settings (then no planning model of its own)."""
        return self == PlanSolver()

    @classmethod
    def parse(cls, text: str) -> PlanSolver:
        """``"ITERATIONS,LS_ITERATIONS,TOLERANCE[,norefsafe]"``, e.g. ``"1,4,1e-8,norefsafe"``.

        Raises:
          ValueError: naming ``plan_solver`` and the field that is wrong.
        """
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("refsafe", "norefsafe")):
            raise ValueError("plan_solver: expected ITERATIONS,LS_ITERATIONS,TOLERANCE[,norefsafe], "
                             f"got {text!r}")  # fmt: skip
        values = []
        for name, raw, kind in zip(("iterations", "ls_iterations", "tolerance"), parts, (int, int, float)):
            try:
                values.append(kind(raw))
            except ValueError:
                raise ValueError(f"plan_solver.{name}: expected {kind.__name__}, got {raw!r}") from None
        return cls(*values, refsafe=len(parts) == 3 or parts[3] == "refsafe")

    def label(self) -> str:
        """The :meth:`parse` form of these settings (``"6,10,1e-08"``)."""
        return f"{self.iterations},{self.ls_iterations},{self.tolerance:g}" + (
            "" if self.refsafe else ",norefsafe")  # fmt: skip

    def apply(self, mj_model) -> None:
        """Set these options on a planning ``mujoco.MjModel`` (host side, in place)."""
        mj_model.opt.iterations = self.iterations
        mj_model.opt.ls_iterations = self.ls_iterations
        mj_model.opt.tolerance = self.tolerance
        if not self.refsafe:
            mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)


# impl="warp": the simulations one vmapped call may step (K samples x S scenes x G variants)
# that compile_scene sizes MJX-Warp's shared contact buffer for by default.
WARP_WORLDS = 4096


def _to_mjx(mj_model, qpos_init: np.ndarray, impl: str = "jax", warp_worlds: int = WARP_WORLDS):
    """``(mjx.Model, mjx.Data)`` of a planar C MuJoCo model at ``qpos_init``.

    With ``impl="warp"`` the data's contact buffer holds ``warp_worlds`` times MJX-Warp's
    own estimate for one world (:func:`compile_scene`).
    """
    try:
        mjx_model = mjx.put_model(mj_model, impl=impl)
    except NotImplementedError as e:  # unsupported features fail here, never in a trace
        raise ValueError(f"scene: MJX cannot compile this scene: {e}") from None
    except RuntimeError as e:  # impl="warp" without warp-lang
        notice = mjx_import.import_notice()
        raise ValueError(f"impl: {impl!r} is not available ({e}"
                         + (f"; {notice}" if notice else "")
                         + "); install it with pip install 'rmpc_jax[warp]'") from None  # fmt: skip
    if impl == "jax" and mj_model.nhfield == 0:
        # MJX keeps geom bounding radii as static metadata for height-field collision
        # grids only. With no height field they are unused, but they differ between object
        # categories and would make every scene of a template recompile: neutralise them.
        fields = dataclasses.replace(
            mjx_model._impl, geom_rbound_hfield=np.zeros_like(mjx_model._impl.geom_rbound_hfield)
        )
        mjx_model = dataclasses.replace(mjx_model, _impl=fields)
    mj_data = mujoco.MjData(mj_model)
    mj_data.qpos[:] = qpos_init
    mujoco.mj_forward(mj_model, mj_data)
    if impl != "warp":
        return mjx_model, mjx.put_data(mj_model, mj_data, impl=impl)
    # MJX-Warp keeps one contact buffer for all the worlds a vmapped call steps, sized for
    # one world unless told; its estimate for one world is that buffer's size (private to
    # MJX, as the height-field radii above).
    one = mjx.put_data(mj_model, mj_data, impl=impl)._impl.naconmax
    return mjx_model, mjx.put_data(mj_model, mj_data, impl=impl, naconmax=one * warp_worlds)


def compile_scene(
    scene: Scene, visual: bool = False, prune_obstacle_pairs: bool = False, impl: str = "jax",
    table_friction: str = "axes", warp_worlds: int = WARP_WORLDS,
    plan_solver: PlanSolver | None = None,
) -> CompiledScene:
    """Compile a validated scene to C MuJoCo and MJX (host side, done once per scene).

    Args:
      scene: a validated :class:`Scene`.
      visual: keep visual geoms in the model (off for planning: they cost MJX time).
      prune_obstacle_pairs: also build a look-ahead model without the contact pairs between
        obstacles (``plan_model``; robot-object and target-obstacle pairs stay). Obstacles
        then pass through each other in the planners' imagination, which only matters when
        a push shoves one obstacle into another, and with 6 objects the look-ahead runs ~1.5x
        faster on CPU (docs/benchmarks.md). The world (``mjx_model``, ``mj_model``) keeps
        every pair.
      impl: MJX physics implementation, one of :data:`IMPLS`: ``"jax"`` (MJX-JAX, the
        default, any JAX device) or ``"warp"`` (MuJoCo Warp through MJX, for NVIDIA GPUs;
        needs the ``warp`` extra). Both step with ``mjx.step`` and batch with ``jax.vmap``.
      warp_worlds: ``impl="warp"`` only: the most simulations one vmapped call steps (the
        look-ahead's K samples, times S scenes and G variants where those are vmapped too).
        MJX-Warp shares one contact buffer among them and drops the contacts past its end
        (printing "broadphase overflow"); it is sized for this many worlds of MJX-Warp's
        estimate for one (48 contacts for the 6-object bench scene). Measured on an H100:
        with the one-world buffer the bench at K = 1024 dropped contacts at every step, and
        4096 worlds' buffer stepped as fast (docs/benchmarks.md).
      table_friction: ``"axes"`` (the default: ``frictionloss`` on each slide joint) or
        ``"isotropic"`` (friction tendons in four directions: an object slides sideways under
        a diagonal push as in the 3D world); :mod:`rmpc_jax.scene.mjcf`.
      plan_solver: the planning model's solver settings (:class:`PlanSolver`); other than
        the model's own (``PlanSolver().as_built``), a look-ahead model with them is built
        (``plan_model``; with ``prune_obstacle_pairs``, pruned too). None: as built. The
        world keeps its own settings.
    """
    if impl not in IMPLS:
        raise ValueError(f"impl: unknown {impl!r}; known: {', '.join(IMPLS)}")
    if not (isinstance(warp_worlds, (int, np.integer)) and not isinstance(warp_worlds, bool)
            and warp_worlds >= 1):  # fmt: skip
        raise ValueError(f"warp_worlds: must be an integer >= 1, got {warp_worlds!r}")
    qpos_init = initial_qpos(scene, "planar")
    xml = scene_mjcf(scene, "planar", visual, posed=False, keyframe=False,
                     table_friction=table_friction)  # fmt: skip
    mj_model = mujoco.MjModel.from_xml_string(xml)
    mjx_model, mjx_data = _to_mjx(mj_model, qpos_init, impl, warp_worlds)
    if plan_solver is not None and not isinstance(plan_solver, PlanSolver):
        raise ValueError(f"plan_solver: expected a PlanSolver or None, got {type(plan_solver).__name__}")
    solver = plan_solver is not None and not plan_solver.as_built
    plan_model = plan_data = plan_mj_model = None
    if prune_obstacle_pairs or solver:
        xml = scene_mjcf(scene, "planar", visual, posed=False, keyframe=False,
                         obstacle_pairs=not prune_obstacle_pairs, table_friction=table_friction)  # fmt: skip
        plan_mj_model = mujoco.MjModel.from_xml_string(xml)
        if solver:
            plan_solver.apply(plan_mj_model)
        plan_model, plan_data = _to_mjx(plan_mj_model, qpos_init, impl, warp_worlds)
    order = scene.compiled_order()
    n = len(order)
    nr = scene.robot.kind_cls().nq
    robot_qpos = np.arange(nr)
    object_qpos = nr + 3 * np.arange(n)[:, None] + np.arange(3)[None, :]
    return CompiledScene(
        scene=scene,
        mj_model=mj_model,
        mjx_model=mjx_model,
        mjx_data=mjx_data,
        arrays=scene_arrays(scene),
        order=order,
        robot_qpos=robot_qpos,
        object_qpos=object_qpos,
        template=scene.template_key(),
        plan_model=plan_model,
        plan_data=plan_data,
        plan_mj_model=plan_mj_model,
        impl=impl,
        table_friction=table_friction,
        plan_solver=plan_solver if solver else None,
    )
