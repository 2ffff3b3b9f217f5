"""Shortest Reeds–Shepp paths in JAX: the car's way to a pose, forward and in reverse.

A car that turns no tighter than radius ``R`` and may reverse reaches any pose by a
shortest path made of at most five arcs of radius ``R`` and straight segments, with at
most two cusps (Reeds & Shepp, *Optimal paths for a car that goes both forwards and
backwards*, Pacific J. Math. 145(2), 1990). Its candidate words (44 here) come from eight
closed-form families (the paper's formulas 8.1–8.11) under three symmetries: time flip
(drive the word in reverse), reflection (swap left and right) and, for the words with a
middle cusp, the backward reading. This module evaluates all 44 at once, branch-free, and
picks the shortest; the family formulas follow the paper as organised in OMPL's
``ReedsSheppStateSpace`` (Kavraki Lab), written here from the equations, not copied.

Used as a feedback law (recompute from the current pose at every step, drive the first
segment) it is the optimal synthesis of Souères & Laumond (*Shortest paths synthesis for
a car-like robot*, IEEE TAC 41(5), 1996): :func:`rmpc_jax.rmp.car_approach` does this for robots
that turn (``RobotState.turn_radius``), toward the pre-push pose behind the target.

Conventions: a pose is ``(x, y, yaw)`` of the rear axle (the point that moves without
side slip); a word is ``kinds`` (5,) in ``{+1 left, -1 right, 0 straight}`` and signed
``lengths`` (5,) in metres (negative: reverse), unused slots 0. Pure, shape-static
functions; vmap them over poses.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Path", "candidates", "end_pose", "first_move", "sample_poses", "shortest_path", "words"]

_PI = float(np.pi)
_ZERO = 1e-6  # tolerance of the formulas' sign conditions (units of R)
_SLOTS = 5


class Path(NamedTuple):
    """A Reeds–Shepp word.

    Attributes:
      kinds: (..., 5) segment kinds, +1 left arc, -1 right arc, 0 straight.
      lengths: (..., 5) signed segment lengths (m; negative: driven in reverse).
      length: (...) total length ``sum |lengths|`` (m); ``inf`` for an invalid word.
    """

    kinds: jax.Array
    lengths: jax.Array
    length: jax.Array


def _mod2pi(a):
    """``a`` wrapped to (-pi, pi]."""
    return _PI - jnp.mod(_PI - a, 2.0 * _PI)


def _polar(x, y):
    return jnp.sqrt(x * x + y * y), jnp.arctan2(y, x)


def _tau_omega(u, v, xi, eta, phi):
    delta = _mod2pi(u - v)
    a = jnp.sin(u) - jnp.sin(delta)
    b = jnp.cos(u) - jnp.cos(delta) - 1.0
    t1 = jnp.arctan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (jnp.cos(delta) - jnp.cos(v) - jnp.cos(u)) + 3.0
    tau = jnp.where(t2 < 0.0, _mod2pi(t1 + _PI), _mod2pi(t1))
    return tau, _mod2pi(tau - u + v - phi)


# Each family: (x, y, phi) of the goal in the start frame, in units of R -> (ok, t, u, v).


def _lsl(x, y, phi):  # formula 8.1, L+ S+ L+
    u, t = _polar(x - jnp.sin(phi), y - 1.0 + jnp.cos(phi))
    v = _mod2pi(phi - t)
    return (t >= -_ZERO) & (v >= -_ZERO), t, u, v


def _lsr(x, y, phi):  # formula 8.2, L+ S+ R+
    r, t1 = _polar(x + jnp.sin(phi), y - 1.0 - jnp.cos(phi))
    r2 = r * r
    u = jnp.sqrt(jnp.maximum(r2 - 4.0, 0.0))
    t = _mod2pi(t1 + jnp.arctan2(2.0, u))
    v = _mod2pi(t - phi)
    return (r2 >= 4.0) & (t >= -_ZERO) & (v >= -_ZERO), t, u, v


def _lrl(x, y, phi):  # formulas 8.3/8.4, L+ R- L
    r, theta = _polar(x - jnp.sin(phi), y - 1.0 + jnp.cos(phi))
    u = -2.0 * jnp.arcsin(jnp.clip(0.25 * r, -1.0, 1.0))
    t = _mod2pi(theta + 0.5 * u + _PI)
    v = _mod2pi(phi - t + u)
    return (r <= 4.0) & (t >= -_ZERO) & (u <= _ZERO), t, u, v


def _lrlr_a(x, y, phi):  # formula 8.7, L+ R+ L- R-
    xi, eta = x + jnp.sin(phi), y - 1.0 - jnp.cos(phi)
    rho = 0.25 * (2.0 + jnp.sqrt(xi * xi + eta * eta))
    u = jnp.arccos(jnp.clip(rho, -1.0, 1.0))
    t, v = _tau_omega(u, -u, xi, eta, phi)
    return (rho <= 1.0) & (t >= -_ZERO) & (v <= _ZERO), t, u, v


def _lrlr_b(x, y, phi):  # formula 8.8, L+ R- L- R+
    xi, eta = x + jnp.sin(phi), y - 1.0 - jnp.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    u = -jnp.arccos(jnp.clip(rho, -1.0, 1.0))
    t, v = _tau_omega(u, u, xi, eta, phi)
    ok = (rho >= 0.0) & (rho <= 1.0) & (u >= -0.5 * _PI) & (t >= -_ZERO) & (v >= -_ZERO)
    return ok, t, u, v


def _lrsl(x, y, phi):  # formula 8.9, L+ R-(pi/2) S- L-
    rho, theta = _polar(x - jnp.sin(phi), y - 1.0 + jnp.cos(phi))
    r = jnp.sqrt(jnp.maximum(rho * rho - 4.0, 0.0))
    u = 2.0 - r
    t = _mod2pi(theta + jnp.arctan2(r, -2.0))
    v = _mod2pi(phi - 0.5 * _PI - t)
    return (rho >= 2.0) & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO), t, u, v


def _lrsr(x, y, phi):  # formula 8.10, L+ R-(pi/2) S- R-
    xi, eta = x + jnp.sin(phi), y - 1.0 - jnp.cos(phi)
    rho, theta = _polar(-eta, xi)
    t = theta
    u = 2.0 - rho
    v = _mod2pi(t + 0.5 * _PI - phi)
    return (rho >= 2.0) & (t >= -_ZERO) & (u <= _ZERO) & (v <= _ZERO), t, u, v


def _lrslr(x, y, phi):  # formula 8.11, L+ R-(pi/2) S- L-(pi/2) R+
    xi, eta = x + jnp.sin(phi), y - 1.0 - jnp.cos(phi)
    rho, theta = _polar(xi, eta)
    u = 4.0 - jnp.sqrt(jnp.maximum(rho * rho - 4.0, 0.0))
    t = _mod2pi(jnp.arctan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
    v = _mod2pi(t - phi)
    return (rho >= 2.0) & (u <= _ZERO) & (t >= -_ZERO) & (v >= -_ZERO), t, u, v


_H = 0.5 * _PI
L_, R_, S_ = 1.0, -1.0, 0.0

# (family, kinds, lengths from (t, u, v), read backward?)
_FAMILIES = (
    (_lsl, (L_, S_, L_), lambda t, u, v: (t, u, v), False),
    (_lsr, (L_, S_, R_), lambda t, u, v: (t, u, v), False),
    (_lrl, (L_, R_, L_), lambda t, u, v: (t, u, v), False),
    (_lrl, (L_, R_, L_), lambda t, u, v: (v, u, t), True),
    (_lrlr_a, (L_, R_, L_, R_), lambda t, u, v: (t, u, -u, v), False),
    (_lrlr_b, (L_, R_, L_, R_), lambda t, u, v: (t, u, u, v), False),
    (_lrsl, (L_, R_, S_, L_), lambda t, u, v: (t, -_H + 0 * t, u, v), False),
    (_lrsr, (L_, R_, S_, R_), lambda t, u, v: (t, -_H + 0 * t, u, v), False),
    (_lrsl, (L_, S_, R_, L_), lambda t, u, v: (v, u, -_H + 0 * t, t), True),
    (_lrsr, (R_, S_, R_, L_), lambda t, u, v: (v, u, -_H + 0 * t, t), True),
    (_lrslr, (L_, R_, S_, L_, R_), lambda t, u, v: (t, -_H + 0 * t, u, -_H + 0 * t, v), False),
)


def words(goal: jax.Array) -> Path:
    """All 44 candidate words from the origin (yaw 0) to ``goal`` (3,), for ``R = 1``.

    Returns:
      :class:`Path` with leading axis 44 (length ``inf`` where a word does not exist).
    """
    x, y, phi = goal[0], goal[1], goal[2]
    c, s = jnp.cos(phi), jnp.sin(phi)
    xb, yb = x * c + y * s, x * s - y * c  # the backward reading's goal
    kinds, lengths, valid = [], [], []
    for fam, kind, build, backward in _FAMILIES:
        gx, gy = (xb, yb) if backward else (x, y)
        # Plain, time flip, reflection, both: the goal transformed, the word mapped back.
        for tf, rf in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
            ok, t, u, v = fam(tf * gx, rf * gy, tf * rf * phi)
            seg = jnp.stack(build(t, u, v)) * tf
            k = jnp.asarray(kind) * rf
            pad = _SLOTS - seg.shape[0]
            lengths.append(jnp.concatenate([seg, jnp.zeros(pad)]))
            kinds.append(jnp.concatenate([k, jnp.zeros(pad)]))
            valid.append(ok)
    lengths, kinds, valid = jnp.stack(lengths), jnp.stack(kinds), jnp.stack(valid)
    total = jnp.where(valid, jnp.sum(jnp.abs(lengths), -1), jnp.inf)
    return Path(kinds, lengths, total)


def _relative(start: jax.Array, goal: jax.Array, radius) -> jax.Array:
    """``goal`` (3,) in the frame of ``start`` (3,), positions divided by ``radius``."""
    d = goal[:2] - start[:2]
    c, s = jnp.cos(start[2]), jnp.sin(start[2])
    return jnp.stack([(c * d[0] + s * d[1]) / radius, (-s * d[0] + c * d[1]) / radius,
                      _mod2pi(goal[2] - start[2])])  # fmt: skip


def candidates(start: jax.Array, goal: jax.Array, radius) -> Path:
    """All 44 words from ``start`` to ``goal`` (rear-axle poses (3,)), lengths in metres."""
    p = words(_relative(start, goal, radius))
    return Path(p.kinds, p.lengths * radius, p.length * radius)


def shortest_path(start: jax.Array, goal: jax.Array, radius) -> Path:
    """The shortest Reeds–Shepp path between rear-axle poses ``start`` and ``goal`` (3,).

    Args:
      start: (3,) ``x, y, yaw`` (m, rad).
      goal: (3,) the same.
      radius: () turning radius ``R`` (m), positive.

    Returns:
      :class:`Path` with kinds (5,), lengths (5,) in metres and its length ().
    """
    p = candidates(start, goal, radius)
    i = jnp.argmin(p.length)
    return Path(p.kinds[i], p.lengths[i], p.length[i])


def _advance(pose, kind, ell, radius):
    """Pose (3,) after driving ``ell`` (signed, m) of a segment of ``kind`` from ``pose``."""
    x, y, th = pose[0], pose[1], pose[2]
    dth = kind * ell / radius
    arc = jnp.abs(kind) > 0.5
    # Straight: x += ell cos th. Arc of signed curvature kind / R: the exact chord.
    sx = jnp.where(arc, radius * kind * (jnp.sin(th + dth) - jnp.sin(th)), ell * jnp.cos(th))
    sy = jnp.where(arc, -radius * kind * (jnp.cos(th + dth) - jnp.cos(th)), ell * jnp.sin(th))
    return jnp.stack([x + sx, y + sy, th + dth])


def _segment_starts(start, path, radius):
    """Start poses (5, 3) of the segments of ``path`` and where each begins (5,) (m)."""
    poses, pose = [], jnp.asarray(start)
    for j in range(_SLOTS):
        poses.append(pose)
        pose = _advance(pose, path.kinds[j], path.lengths[j], radius)
    begin = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jnp.abs(path.lengths))[:-1]])
    return jnp.stack(poses), begin, pose


def end_pose(start: jax.Array, path: Path, radius) -> jax.Array:
    """Pose (3,) reached by driving ``path`` (kinds/lengths (5,)) from ``start`` (3,)."""
    pose = _segment_starts(start, path, radius)[2]
    return pose.at[2].set(_mod2pi(pose[2]))


def sample_poses(start: jax.Array, path: Path, radius, num: int) -> jax.Array:
    """``num`` poses (num, 3) along ``path`` from ``start``, evenly spaced in arc length.

    The i-th lies ``(i + 1/2) / num`` of the way (so neither end is included). A path of
    infinite length (an invalid word) gives non-finite poses.
    """
    starts, begin, _ = _segment_starts(start, path, radius)
    total = jnp.sum(jnp.abs(path.lengths))
    s = (jnp.arange(num) + 0.5) / num * total  # (num,)
    j = jnp.clip(jnp.sum(s[:, None] >= begin[None, 1:], -1), 0, _SLOTS - 1)  # segment of each
    ell = jnp.sign(path.lengths[j]) * (s - begin[j])
    return jax.vmap(_advance, (0, 0, 0, None))(starts[j], path.kinds[j], ell, radius)


def first_move(path: Path, eps: float = 1e-4) -> tuple[jax.Array, jax.Array, jax.Array]:
    """What to drive now along ``path``.

    Segments up to ``eps`` (m) long are skipped: a car with momentum that overshoots a cusp
    by a few centimetres goes on with the next segment instead of returning to it.

    Returns:
      gear () +1 forward, -1 reverse (+1 for an empty path);
      kind () of the first non-empty segment (+1 left, -1 right, 0 straight);
      run () metres until the first cusp or the end of the path (where to stop).
    """
    nonempty = jnp.abs(path.lengths) > eps
    j = jnp.argmax(nonempty)
    has = jnp.any(nonempty)
    gear = jnp.where(has & (path.lengths[j] < 0.0), -1.0, 1.0)
    kind = jnp.where(has, path.kinds[j], 0.0)
    # Segments from j on, in the same gear, before the first one in the other gear.
    idx = jnp.arange(_SLOTS)
    other = nonempty & (jnp.sign(path.lengths) != gear) & (idx >= j)
    cusp = jnp.where(jnp.any(other), jnp.argmax(other), _SLOTS)
    run = jnp.sum(jnp.where((idx >= j) & (idx < cusp), jnp.abs(path.lengths), 0.0))
    return gear, kind, run


def first_cusp(start: jax.Array, path: Path, radius, eps: float = 1e-4) -> tuple[jax.Array, jax.Array]:
    """Where ``path`` from ``start`` (3,) first reverses: the end of :func:`first_move`'s run.

    Returns:
      ``(pose (3,), has ())``: the pose at the first cusp (the path's end where it has none)
      and whether the path reverses there (a segment longer than ``eps`` in the other gear
      follows).
    """
    gear, _, _ = first_move(path, eps)
    nonempty = jnp.abs(path.lengths) > eps
    j = jnp.argmax(nonempty)
    idx = jnp.arange(_SLOTS)
    other = nonempty & (jnp.sign(path.lengths) != gear) & (idx >= j)
    has = jnp.any(other)
    cusp = jnp.where(has, jnp.argmax(other), _SLOTS)
    run = Path(path.kinds, jnp.where(idx < cusp, path.lengths, 0.0), path.length)
    return end_pose(start, run, radius), has
