"""C MuJoCo physics for the look-ahead: the planners' ``backend="c"`` for CPU hosts.

The look-ahead (:func:`rmpc_jax.physics.rollout.lookahead`) needs only the state between control
steps: the RMPflow field, the controller and the reward read qpos and qvel. So the physics
of a control step can run in C MuJoCo while everything else stays jitted JAX.
:class:`CPhysics` is a drop-in for :func:`rmpc_jax.physics.mjx.physics_step`: inside jitted
code it is a host call (:func:`rmpc_jax.physics.c_step.c_step_primitive`) that steps the K samples
of one control step on a ``mujoco.batch.Batch`` (a persistent thread pool, one simulation
per sample). A look-ahead of horizon H makes H host calls.

**Model.** The callback runs a copy of the template's ``MjModel`` with the values of the
traced ``mjx.Model`` it is given: every floating-point ``jax.Array`` field (masses,
inertias, geom sizes, frictions, damping, solver parameters, the constants
``mj_setConst`` derives) is written into the copy, so the per-scene
:class:`rmpc_jax.planners.SceneParams` drive the C model as they drive MJX, and scenes of
one template share one compiled planner. A value that rounds to the template's float32
value keeps the template's float64 value. Integer fields are structure or rendering. What
MJX keeps static (sizes, solver options, the structure, mesh vertices) is checked against
the template when the function is traced, and a mismatch is a ``ValueError`` there.

**State.** A control step carries qpos, qvel, act and qacc_warmstart. The other fields of
the returned ``mjx.Data`` (kinematics, contacts, time) are the input's, and stale. A
simulation that MuJoCo flags unstable (its qpos, qvel or qacc warnings) returns NaN, as
MJX's would, so that the look-ahead scores it ``-inf``.

**Batching and the host call.** Under the look-ahead's vmap over K, and any outer vmap (S
scenes), one host call (:func:`rmpc_jax.physics.c_step.c_step_primitive`) steps all the
simulations of a control step, each on its scene's model.

**Integrator.** MJX's ``implicitfast`` solves ``(M - h D) qacc = f`` with the dense
velocity derivative ``D`` of the actuator forces; C MuJoCo's ``implicitfast`` factors
``M - h D`` on the sparsity of ``M``, so an entry of ``D`` where ``M`` is structurally zero
is dropped. A site transmission (the RC car's rear-axle actuators) couples the slides and
the hinge of a planar base whose ``M`` is diagonal, and C's ``implicitfast`` then lets the
car slip sideways and turn late. For such a model (:func:`drops_coupling`) the C copy
steps with ``implicit``, which keeps all of ``D`` (and adds the velocity derivative of the
bias forces, zero for a planar base); it then steps as MJX does
(``tests/test_c_backend.py``). Other models keep ``implicitfast``.

**Precision.** C MuJoCo steps in float64; the state crosses back in float32 after each
control step.
"""

from __future__ import annotations

import collections
import copy
import functools
import math
import os
import threading
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import batch as mj_batch

from rmpc_jax.physics.c_step import c_step_primitive

# MuJoCo warnings that mean a simulation went unstable (mjtWarning).
_UNSTABLE = [
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
]
# Sizes and structure arrays that MJX keeps static; the template must have the same.
_SIZES = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "npair", "nmocap", "neq", "ntendon")
_STRUCTURE = (
    "body_parentid", "jnt_type", "jnt_qposadr", "jnt_dofadr", "geom_type", "geom_bodyid",
    "geom_dataid", "pair_geom1", "pair_geom2", "pair_dim", "actuator_trntype",
    "actuator_trnid", "actuator_dyntype", "actuator_gaintype", "actuator_biastype",
)  # fmt: skip
_OPTIONS = ("iterations", "ls_iterations", "jacobian", "cone", "disableflags", "enableflags",
            "integrator", "solver")  # fmt: skip
_MODEL_CACHE = 256  # C models kept (an LRU): more than the scenes x model variants one call steps


def drops_coupling(mj_model: Any) -> bool:
    """Whether C MuJoCo's ``implicitfast`` drops actuator couplings of ``mj_model``.

    True when the model integrates with ``implicitfast`` and an actuator's force acts on
    two degrees of freedom whose entry of the mass matrix is outside C MuJoCo's sparsity of
    ``M`` (a site, body or slider-crank transmission on a body with several joints, or a
    tendon across joints), so that ``M - h D`` loses that entry of ``D``.
    """
    m = mj_model
    if m.opt.integrator != int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST) or m.nu == 0:
        return False
    pattern = set()
    for i in range(m.nv):
        adr = m.M_rowadr[i]
        pattern.update((i, int(j)) for j in m.M_colind[adr:adr + m.M_rownnz[i]])
    trn = mujoco.mjtTrn
    for a in range(m.nu):
        kind, target = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
        if kind in (int(trn.mjTRN_JOINT), int(trn.mjTRN_JOINTINPARENT)):
            continue
        if kind == int(trn.mjTRN_TENDON):
            dofs = _tendon_dofs(m, target)
        else:  # site, body, slider-crank: every dof that moves the body
            body = int(m.site_bodyid[target]) if kind != int(trn.mjTRN_BODY) else target
            dofs = _chain_dofs(m, body)
        if any((i, j) not in pattern for i in dofs for j in dofs if j <= i):
            return True
    return False


def _chain_dofs(m: Any, body: int) -> list[int]:
    dofs = []
    while body > 0:
        n, adr = int(m.body_dofnum[body]), int(m.body_dofadr[body])
        dofs.extend(range(adr, adr + n))
        body = int(m.body_parentid[body])
    return dofs


def _tendon_dofs(m: Any, tendon: int) -> list[int]:
    adr = int(m.ten_J_rowadr[tendon])
    return [int(j) for j in m.ten_J_colind[adr:adr + m.ten_J_rownnz[tendon]]]


def _fields(obj: Any, path: tuple[str, ...] = ()):
    """``(path, value)`` of every leaf field of an MJX dataclass, nested ones included."""
    for name in obj.__dataclass_fields__:
        v = getattr(obj, name)
        if hasattr(v, "__dataclass_fields__") and not isinstance(v, type):
            yield from _fields(v, (*path, name))
        else:
            yield (*path, name), v


def _mj_path(path: tuple[str, ...]) -> tuple[str, ...]:
    """The MjModel attribute path of an ``mjx.Model`` field (MJX's ``_impl`` level dropped)."""
    return tuple(p for p in path if p != "_impl")


def _mj_get(mj_model: Any, path: tuple[str, ...]) -> Any:
    obj = mj_model
    for p in path:
        obj = getattr(obj, p, None)
        if obj is None:
            return None
    return obj


def _mj_set(mj_model: Any, path: tuple[str, ...], value: np.ndarray) -> None:
    obj = _mj_get(mj_model, path[:-1])
    cur = getattr(obj, path[-1])
    if isinstance(cur, np.ndarray):
        cur[...] = value.reshape(cur.shape)
    else:
        setattr(obj, path[-1], float(value.reshape(())))


def env_threads() -> int:
    """``OMP_NUM_THREADS`` as a thread count, 0 where it is unset or not a positive integer."""
    try:
        n = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:
        return 0
    return max(n, 0)


class CPhysics:
    """C MuJoCo control steps for jitted look-aheads (a :data:`~rmpc_jax.physics.rollout.PhysicsStep`).

    ``physics(model, data, ctrl, substeps)`` has the signature and results of
    :func:`rmpc_jax.physics.mjx.physics_step` for the fields a rollout reads (module docstring).
    One instance serves any number of planners, scenes and traces of its template; host
    calls are serialized by a lock.

    Args:
      mj_model: the template's ``mujoco.MjModel`` (copied; later edits do not reach it).
      nthread: threads of the C batch; 0: ``OMP_NUM_THREADS`` where it is set (a Ray task
        sets it to its CPUs, :mod:`rmpc_jax.study.cluster`), else one per core.
    """

    def __init__(self, mj_model: Any, nthread: int = 0):
        if not isinstance(mj_model, mujoco.MjModel):
            raise ValueError(f"mj_model: expected a mujoco.MjModel, got {type(mj_model).__name__}")
        if not (isinstance(nthread, int) and nthread >= 0):
            raise ValueError(f"nthread: must be an integer >= 0, got {nthread!r}")
        self._template = copy.copy(mj_model)
        self._integrator = int(
            mujoco.mjtIntegrator.mjINT_IMPLICIT if drops_coupling(mj_model)
            else mj_model.opt.integrator
        )  # fmt: skip
        self._nthread = nthread or env_threads()
        self._lock = threading.Lock()
        self._models: collections.OrderedDict[bytes, Any] = collections.OrderedDict()
        self._batches: dict[int, tuple[Any, Any, np.ndarray]] = {}  # n -> (Batch, models, cols)
        self._base: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def nthread(self) -> int:
        """The C batch's threads (0: one per core)."""
        return self._nthread

    # ------------------------------------------------------------------ trace time

    def layout(self, model: Any) -> tuple[tuple[tuple[str, ...], tuple[int, ...]], ...]:
        """The traced float fields of ``model`` as ``(path, shape)``, checked against the template.

        Raises:
          ValueError: ``model`` was not put from a model of the template's structure.
        """
        mj = self._template
        impl = getattr(getattr(model, "impl", None), "name", "JAX")
        if impl != "JAX":  # other implementations keep their own data in model._impl
            raise ValueError(
                f"backend: 'c' reads the look-ahead's values from an impl='jax' mjx.Model, "
                f"got impl={impl.lower()!r}"
            )
        for name in _SIZES:
            a, b = getattr(model, name), getattr(mj, name)
            if int(a) != int(b):
                raise ValueError(self._mismatch(f"{name} ({a} against {b})"))
        for name in _OPTIONS:
            a, b = getattr(model.opt, name), getattr(mj.opt, name)
            if int(a) != int(b):
                raise ValueError(self._mismatch(f"opt.{name} ({int(a)} against {int(b)})"))
        out = []
        for path, v in _fields(model):
            if path[-1] in _STRUCTURE and isinstance(v, np.ndarray):
                ref = _mj_get(mj, _mj_path(path))
                if ref is None or ref.shape != v.shape or not np.array_equal(ref, v):
                    raise ValueError(self._mismatch(".".join(path)))
            if not isinstance(v, jax.Array) or not jnp.issubdtype(v.dtype, jnp.floating):
                continue
            ref = _mj_get(mj, _mj_path(path))
            if ref is None:
                raise ValueError(
                    f"backend: 'c' cannot apply the traced mjx.Model field {'.'.join(path)}: "
                    "C MuJoCo's MjModel has no such field"
                )
            if np.size(ref) != v.size:
                shapes = f"{v.shape} against {np.shape(ref)}"
                raise ValueError(self._mismatch(f"the shape of {'.'.join(path)} ({shapes})"))
            out.append((path, tuple(v.shape)))
        self._check_meshes(model)
        return tuple(out)

    def _check_meshes(self, model: Any) -> None:
        """Mesh vertices are static in MJX: the meshes geoms use must be the template's."""
        mj = self._template
        for g in np.flatnonzero(mj.geom_type == int(mujoco.mjtGeom.mjGEOM_MESH)):
            i = int(mj.geom_dataid[g])
            ref = mj.mesh_vert[mj.mesh_vertadr[i]:][: mj.mesh_vertnum[i]]
            verts = np.asarray(model.mesh_vert)[model.mesh_vertadr[i]:][: model.mesh_vertnum[i]]
            if verts.shape != ref.shape or not np.allclose(verts, ref, atol=1e-6):
                raise ValueError(
                    f"backend: 'c' cannot run this scene on the C model: geom {g}'s mesh differs "
                    "from the template's (MJX keeps meshes static); build the planner from a "
                    "scene with the same meshes"
                )

    @staticmethod
    def _mismatch(what: str) -> str:
        return (
            f"mj_model: the look-ahead's mjx.Model and the C model differ in {what}: pass the "
            "MjModel the look-ahead model was put from (compiled.mj_model; with "
            "prune_obstacle_pairs=True, the pruned model)"
        )

    def __call__(self, model: Any, data: Any, ctrl: jax.Array, substeps: int) -> Any:
        """Apply ``ctrl`` (nu,) and advance ``substeps`` C MuJoCo steps (traceable)."""
        if data.history.size or data.mocap_pos.size:
            raise ValueError("backend: 'c' carries no actuator history or mocap bodies")
        layout = self.layout(model)
        leaves = [functools.reduce(getattr, path, model) for path, _ in layout]
        flat = jnp.concatenate([jnp.ravel(v).astype(jnp.float32) for v in leaves])  # (P,)
        sizes = self._sizes()
        # One packed state: one argument of the host call instead of five.
        parts = (data.qpos, data.qvel, data.act, data.qacc_warmstart, ctrl)
        state = jnp.concatenate([x.astype(data.qpos.dtype) for x in parts])  # (nq+2nv+na+nu,)
        host = functools.partial(self._host, layout, int(substeps), sizes)
        out = c_step_primitive().bind(flat, state, host=host, width=sum(sizes[:4]))
        q, v, a, w = jnp.split(out, np.cumsum(sizes[:3]))
        return data.replace(qpos=q, qvel=v, act=a, qacc_warmstart=w)

    def _sizes(self) -> tuple[int, int, int, int, int]:
        """Widths of the packed state: qpos, qvel, act, qacc_warmstart, ctrl."""
        m = self._template
        return (m.nq, m.nv, m.na, m.nv, m.nu)

    # ------------------------------------------------------------------ host side

    def _host(self, layout, substeps, sizes, flat, state):
        """The callback: ``(*M, P)`` model vectors, ``(*B, nq + 2 nv + na + nu)`` states."""
        flat, state = np.asarray(flat), np.asarray(state)
        nb = flat.ndim - 1
        lead = np.broadcast_shapes(flat.shape[:nb], state.shape[:nb])
        n = math.prod(lead)
        rows = np.broadcast_to(state, lead + state.shape[nb:]).reshape(n, -1)
        model_rows = flat.reshape(-1, flat.shape[-1])
        with self._lock:
            if len(model_rows) == 1:
                models = self._model(layout, model_rows[0])
            else:
                per_row = [self._model(layout, r) for r in model_rows]
                which = np.broadcast_to(
                    np.arange(len(model_rows)).reshape(flat.shape[:nb]), lead
                ).ravel()
                models = [per_row[i] for i in which]
            b, cols = self._batch(n, models)
            b.state[:, cols] = rows  # one write: the packed layout's columns of the state rows
            before = b.warning[:, _UNSTABLE, 1].sum(axis=1)
            bad = np.zeros(n, bool)
            try:
                b.step(nstep=substeps)
            except mj_batch.SimulationError as e:  # those simulations kept their old state
                bad[e.ids] = True
            bad |= b.warning[:, _UNSTABLE, 1].sum(axis=1) > before
            out = b.state[:, cols[: sum(sizes[:4])]].astype(state.dtype)
        out[bad] = np.nan
        return out.reshape(lead + (out.shape[-1],))

    def _batch(self, n: int, models: Any):
        """The batch of n simulations on ``models`` (one, or one per simulation), and columns.

        The columns are those of the batch's state rows that hold the packed ``(qpos, qvel,
        act, qacc_warmstart, ctrl)``.
        """
        b, current, cols = self._batches.get(n, (None, None, None))
        if b is None:
            b = mj_batch.Batch(self._template, n, self._nthread)
            b.reset()
            # bind() gives views of the state rows: their offsets into a row are the columns.
            names = ("qpos", "qvel", "act", "qacc_warmstart", "ctrl")
            row0 = b.state.ctypes.data
            cols = np.concatenate([
                (b.bind(name).ctypes.data - row0) // b.state.itemsize + np.arange(k)
                for name, k in zip(names, self._sizes())
            ]).astype(np.intp)  # fmt: skip
        same = current is models or (
            isinstance(models, list) and isinstance(current, list)
            and len(models) == len(current) and all(x is y for x, y in zip(models, current))
        )  # fmt: skip
        if not same:
            b.set_models(models)
        self._batches[n] = (b, models, cols)
        return b, cols

    def _model(self, layout, row: np.ndarray):
        """The template with one scene's traced values (cached by value)."""
        key = row.tobytes()
        m = self._models.get(key)
        if m is not None:
            self._models.move_to_end(key)
            return m
        m = copy.copy(self._template)
        off = 0
        for path, shape in layout:
            size = math.prod(shape)
            given = row[off:off + size]
            off += size
            base, base32 = self._template_values(path)
            _mj_set(m, _mj_path(path), np.where(base32 == given, base, given.astype(np.float64)))
        m.opt.integrator = self._integrator  # module docstring, "Integrator"
        # Let an unstable state show as NaN (as in MJX) rather than be reset to qpos0.
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self._models[key] = m
        if len(self._models) > _MODEL_CACHE:
            self._models.popitem(last=False)
        return m

    def _template_values(self, path):
        """The template's value of a field, flat, in float64 and rounded to float32."""
        if path not in self._base:
            base = np.ravel(np.asarray(_mj_get(self._template, _mj_path(path)), np.float64))
            self._base[path] = (base, base.astype(np.float32))
        return self._base[path]
