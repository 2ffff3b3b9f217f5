"""MuJoCo Warp physics for the look-ahead, its state kept on the Warp side: ``backend="warp"``.

MJX's ``impl="warp"`` runs every ``mjx.step`` as one foreign call that carries the whole
``mjx.Data`` and ``mjx.Model`` across (~280 buffers) and rebuilds MuJoCo Warp's data from
them, five times per control step. The look-ahead reads only qpos and qvel between control
steps (:mod:`rmpc_jax.physics.rollout`), so :class:`WarpPhysics` keeps one ``mujoco_warp.Data`` of
all the worlds of a call resident on the GPU and moves only the state across, once per
control step:

* in: the look-ahead model's floating-point values (one flat vector), qpos, qvel,
  qacc_warmstart and ctrl of every world;
* on the Warp side: ``substeps`` ``mujoco_warp.step`` calls, captured once in a CUDA graph
  per (worlds, substeps) and replayed;
* out: qpos, qvel and qacc_warmstart.

A look-ahead of horizon H is H such calls; the RMPflow field, the controller and the reward
stay jitted JAX between them (:func:`rmpc_jax.physics.rollout.lookahead`), batched over K by its
``vmap``. The foreign call is Warp's ``jax_callable``; under ``vmap`` it sees the K (times
any outer batch) worlds at once, and an unbatched input (the shared initial state) is
broadcast to every world.

**Model.** The Warp model is put from the template's ``MjModel`` once; every floating-point
field of the traced ``mjx.Model`` that MuJoCo Warp has under the same name and size
(masses, inertias, geom sizes, frictions, solver parameters, the timestep, the constants
``mj_setConst`` derives) is a view into one flat device vector, overwritten from the traced
model at every call, so the scenes of one template share one compiled planner, as with
``backend="c"`` (:mod:`rmpc_jax.physics.c`). A field whose values differ from MuJoCo
Warp's own at setup (another layout) is left out and listed in :attr:`WarpPhysics.skipped`.
One call steps one model: per-rollout model fields (``lookahead(model_fields=...)``) and a
``vmap`` over scenes with different models are refused.

**Buffers.** MuJoCo Warp shares one contact buffer among the worlds of a call and drops the
contacts past its end. :func:`scene_buffers` measures the contacts and constraint rows of the
scene in C MuJoCo (random pushes from the initial state) and sizes the buffer at the worlds
times four times the most contacts seen, and ``njmax`` at twice the most rows.

Needs ``warp-lang`` (the ``warp`` extra) and, for speed and graph capture, an NVIDIA GPU; on
a CPU host it runs through Warp's CPU back end, uncaptured (tests only).
"""

import dataclasses
import importlib.util
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

# A field needs this relative agreement between the traced model and MuJoCo Warp's own at
# setup to be driven from the traced model (float32 round-off of the same value).
_SAME_VALUE = 1e-5
_PROBE_ROLLOUTS = 32  # C MuJoCo rollouts of random controls that measure the buffers
_PROBE_STEPS = 150
# Buffers hold this many times the most contacts and rows measured: a look-ahead's pushes
# press objects together more often than the probe's.
_CONTACT_MARGIN = 4
_ROW_MARGIN = 2
# Whether MuJoCo Warp prints a line for every world whose Newton solve or line search stops
# at its iteration cap (its default), when WarpPhysics is not told. The planning model's
# float32 solve never reaches MuJoCo's default tolerance, so with it on a look-ahead prints
# thousands; buffer overflows (dropped contacts, rows) are printed either way.
SOLVER_WARNINGS = True


def available() -> bool:
    """Whether ``warp-lang`` is installed (MuJoCo Warp ships inside ``mujoco-mjx``)."""
    return importlib.util.find_spec("warp") is not None


def gpu_available() -> bool:
    """Whether Warp is installed and both JAX and Warp see an NVIDIA GPU."""
    if not available() or jax.default_backend() != "gpu":
        return False
    import warp as wp

    return wp.get_cuda_device_count() > 0


@dataclasses.dataclass(frozen=True)
class Buffers:
    """MuJoCo Warp's per-world buffer sizes for a scene.

    Attributes:
      contacts: contacts per world; the shared buffer holds ``worlds * contacts``.
      rows: constraint rows per world (``njmax``).
      measured_contacts: the most contacts one C MuJoCo world had in the probe.
      measured_rows: the most constraint rows one C MuJoCo world had in the probe.
    """

    contacts: int
    rows: int
    measured_contacts: int
    measured_rows: int


def scene_buffers(mj_model: Any, qpos0: np.ndarray | None = None, seed: int = 0) -> Buffers:
    """Contact and constraint-row buffers per world, measured on ``mj_model`` in C MuJoCo.

    From ``qpos0`` (default: the model's ``qpos0``), ``_PROBE_ROLLOUTS`` rollouts of
    ``_PROBE_STEPS`` steps count the contacts and rows at every step: rollouts of uniformly
    random controls (held for 5 steps), and, where the first two actuators drive the
    robot's x and y slides (the pusher), pushes aimed through each object's centre (its
    planar joints' first two qpos). The buffers hold ``_CONTACT_MARGIN`` times the most
    contacts seen (at least 8) and ``_ROW_MARGIN`` times the most rows.
    """
    m = mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    slides = m.nu >= 2 and all(
        m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        and m.jnt_qposadr[m.actuator_trnid[a, 0]] == a for a in (0, 1)
    )  # fmt: skip
    # Objects: the x slide of every further planar body (three joints x, y, yaw).
    targets = [int(m.jnt_qposadr[j]) for j in range(m.njnt)
               if m.jnt_bodyid[j] != m.jnt_bodyid[0] and m.jnt_qposadr[j] == m.jnt_qposadr[
                   m.body_jntadr[m.jnt_bodyid[j]]]] if slides else []  # fmt: skip
    ncon = nefc = 0
    for r in range(_PROBE_ROLLOUTS + len(targets)):
        mujoco.mj_resetData(m, d)
        if qpos0 is not None:
            d.qpos[:] = qpos0
        mujoco.mj_forward(m, d)
        aim = targets[r - _PROBE_ROLLOUTS] if r >= _PROBE_ROLLOUTS else None
        for t in range(_PROBE_STEPS):
            if aim is not None:  # through the object's centre, at full speed
                v = d.qpos[aim:aim + 2] - d.qpos[:2]
                d.ctrl[:2] = np.clip(hi[:2] * v / max(np.linalg.norm(v), 1e-9), lo[:2], hi[:2])
            elif t % 5 == 0:
                d.ctrl[:] = rng.uniform(lo, hi)
            mujoco.mj_step(m, d)
            ncon, nefc = max(ncon, int(d.ncon)), max(nefc, int(d.nefc))
    return Buffers(max(8, _CONTACT_MARGIN * ncon), max(4, _ROW_MARGIN * nefc), ncon, nefc)


def _float_fields(obj: Any, path: tuple[str, ...] = ()):
    """``(path, value)`` of the floating-point array fields of an MJX model (and its opt, stat)."""
    for f in dataclasses.fields(obj):
        if f.name.startswith("_"):
            continue
        v = getattr(obj, f.name)
        if f.name in ("opt", "stat"):
            yield from _float_fields(v, (*path, f.name))
        elif isinstance(v, (jax.Array, np.ndarray)) and jnp.issubdtype(v.dtype, jnp.floating):
            yield (*path, f.name), v


class _World:
    """The resident MuJoCo Warp data of one call's worlds, and its captured step graph."""

    def __init__(self, physics: "WarpPhysics", nworld: int):
        import warp as wp

        mjw = physics.mjw
        self.nworld = nworld
        with wp.ScopedDevice(physics.device):
            self.data = mjw.make_data(physics.mj_model, nworld=nworld,
                                      naconmax=nworld * physics.buffers.contacts,
                                      njmax=physics.buffers.rows)  # fmt: skip
        self.graphs: dict[int, Any] = {}

    def graph(self, physics: "WarpPhysics", substeps: int):
        """The CUDA graph of ``substeps`` steps (captured on first use; None on a CPU)."""
        import warp as wp

        if not physics.device.is_cuda:
            return None
        if substeps not in self.graphs:
            # One step outside the capture loads every module the step launches.
            physics.mjw.step(physics.model, self.data)
            with wp.ScopedCapture(device=physics.device) as capture:
                for _ in range(substeps):
                    physics.mjw.step(physics.model, self.data)
            self.graphs[substeps] = capture.graph
        return self.graphs[substeps]


class WarpPhysics:
    """MuJoCo Warp look-ahead physics with resident data: a :data:`~rmpc_jax.physics.rollout.PhysicsStep`.

    Args:
      mj_model: the ``mujoco.MjModel`` the look-ahead's ``mjx.Model`` was put from
        (``compiled.lookahead_mj_model``).
      model: the look-ahead's ``mjx.Model`` (any impl); fixes which of its fields drive the
        Warp model (module docstring).
      buffers: per-world buffer sizes (default: :func:`scene_buffers` of ``mj_model``).
      graph: capture the substeps in a CUDA graph (GPU only).
      solver_warnings: keep MuJoCo Warp's prints of solver and line-search iteration caps
        (None: :data:`SOLVER_WARNINGS`); the prints of buffer overflows stay on.

    Raises:
      ValueError: without ``warp-lang``, or for a model with actuator activations.
    """

    def __init__(self, mj_model: Any, model: Any, buffers: Buffers | None = None,
                 graph: bool = True, solver_warnings: bool | None = None):  # fmt: skip
        if not available():
            raise ValueError("backend: 'warp' needs warp-lang; install it with "
                             "pip install 'rmpc_jax[warp]'")  # fmt: skip
        if mj_model.na:
            raise ValueError("backend: 'warp' carries no actuator activations (na > 0)")
        import warp as wp
        from mujoco.mjx.third_party import mujoco_warp as mjw

        wp.init()
        self.mjw = mjw
        self.mj_model = mj_model
        self.device = wp.get_device("cuda:0" if jax.default_backend() == "gpu" else "cpu")
        self.buffers = buffers or scene_buffers(mj_model)
        self.use_graph = graph
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(mj_model)
        self.solver_warnings = SOLVER_WARNINGS if solver_warnings is None else bool(solver_warnings)
        if not self.solver_warnings:  # a compile-time switch of MuJoCo Warp's kernels
            limits = int(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)
            self.model.opt.warn_overflow = int(self.model.opt.warn_overflow) & ~limits
        self.fields, self.skipped, self._flat = self._bind_fields(model)
        self.size = int(self._flat.shape[0])
        self._worlds: dict[int, _World] = {}
        self._load, self._store = _kernels()
        f1, f2 = wp.array(dtype=float), wp.array2d(dtype=float)

        def step(flat: f1, qpos: f2, qvel: f2, qacc: f2, ctrl: f2, substeps: int,
                 qpos_out: f2, qvel_out: f2, qacc_out: f2):  # fmt: skip
            self._step(flat, qpos, qvel, qacc, ctrl, substeps, qpos_out, qvel_out, qacc_out)

        # Graphs are captured here, per (worlds, substeps), not by jax_callable: the resident
        # data must exist before a capture, and its size is known only at the first call.
        self._call = wp.jax_callable(step, num_outputs=3, graph_mode=wp.JaxCallableGraphMode.NONE,
                                  vmap_method="expand_dims")  # fmt: skip
        nq, nv = mj_model.nq, mj_model.nv
        self._dims = {"qpos_out": (1, nq), "qvel_out": (1, nv), "qacc_out": (1, nv)}

    def _bind_fields(self, model: Any):
        """Make the Warp model's fields that the traced model drives views of one flat vector."""
        import warp as wp

        picked, skipped, chunks = [], [], []
        for path, value in _float_fields(model):
            owner = self.model
            for p in path[:-1]:
                owner = getattr(owner, p, None)
            arr = getattr(owner, path[-1], None)
            if not isinstance(arr, wp.array) or arr.size == 0:
                continue
            own = arr.numpy()
            if own.dtype != np.float32:
                continue
            own = own.reshape(-1)
            mine = np.asarray(value, np.float32).reshape(-1)
            if mine.size != own.size:
                skipped.append(".".join(path))
                continue
            if not np.allclose(mine, own, rtol=_SAME_VALUE, atol=_SAME_VALUE):
                skipped.append(".".join(path))
                continue
            picked.append((path, owner, arr))
            chunks.append(own)
        flat = wp.array(np.concatenate(chunks) if chunks else np.zeros(1, np.float32),
                        dtype=wp.float32, device=self.device)  # fmt: skip
        offset = 0
        for path, owner, arr in picked:
            view = wp.array(ptr=flat.ptr + 4 * offset, dtype=arr.dtype, shape=arr.shape,
                            device=self.device)  # fmt: skip
            setattr(owner, path[-1], view)
            offset += arr.numpy().size
        return tuple(p for p, _, _ in picked), tuple(skipped), flat

    def model_vector(self, model: Any) -> jax.Array:
        """(F,) the traced model's values of :attr:`fields`, in the flat vector's order."""
        values = {p: v for p, v in _float_fields(model)}
        return jnp.concatenate([jnp.ravel(values[p]).astype(jnp.float32) for p in self.fields])

    def _world(self, nworld: int) -> _World:
        if nworld not in self._worlds:
            self._worlds[nworld] = _World(self, nworld)
        return self._worlds[nworld]

    def _step(self, flat, qpos, qvel, qacc, ctrl, substeps: int, qpos_out, qvel_out, qacc_out):
        """The foreign call: load the state of every world, step, store it (Warp arrays)."""
        import warp as wp

        nworld = ctrl.shape[0]
        if flat.shape[0] != self.size:
            raise ValueError("backend: 'warp' steps one model per call: per-rollout model "
                             "fields and a vmap over scenes of different models are not supported")  # fmt: skip
        for name, a in (("qpos", qpos), ("qvel", qvel), ("qacc_warmstart", qacc)):
            if a.shape[0] not in (1, nworld):
                raise ValueError(f"backend: 'warp': {name} has {a.shape[0]} worlds, ctrl {nworld}")
        w = self._world(nworld)
        d = w.data
        # The graph first: its capture steps the resident data once, before this call's state.
        graph = w.graph(self, substeps) if self.use_graph else None
        wp.copy(self._flat, flat)
        wp.launch(self._load, dim=nworld, inputs=[qpos, qvel, qacc, ctrl],
                  outputs=[d.qpos, d.qvel, d.qacc_warmstart, d.ctrl])  # fmt: skip
        if graph is not None:
            wp.capture_launch(graph)
        else:
            for _ in range(substeps):
                self.mjw.step(self.model, d)
        wp.launch(self._store, dim=nworld, inputs=[d.qpos, d.qvel, d.qacc_warmstart],
                  outputs=[qpos_out, qvel_out, qacc_out])  # fmt: skip

    def __call__(self, model: Any, data: Any, ctrl: jax.Array, substeps: int) -> Any:
        """Apply ``ctrl`` (nu,) and advance ``substeps`` steps (one sample; vmap batches it)."""
        qpos, qvel, qacc = self._call(
            self.model_vector(model), data.qpos[None], data.qvel[None],
            data.qacc_warmstart[None], ctrl[None], int(substeps), output_dims=self._dims,
        )  # fmt: skip
        return data.replace(qpos=qpos[0], qvel=qvel[0], qacc_warmstart=qacc[0])


_KERNELS = None


def _kernels():
    """``(load, store)``: the Warp kernels that move the state in and out (built on first use)."""
    global _KERNELS
    if _KERNELS is None:
        import warp as wp

        @wp.kernel
        def load(qpos_in: wp.array2d(dtype=float), qvel_in: wp.array2d(dtype=float),
                 qacc_in: wp.array2d(dtype=float), ctrl_in: wp.array2d(dtype=float),
                 qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
                 qacc: wp.array2d(dtype=float), ctrl: wp.array2d(dtype=float)):  # fmt: skip
            w = wp.tid()
            # An input of one world (the shared initial state) is broadcast to all.
            wq = wp.min(w, qpos_in.shape[0] - 1)
            wv = wp.min(w, qvel_in.shape[0] - 1)
            wa = wp.min(w, qacc_in.shape[0] - 1)
            for i in range(qpos.shape[1]):
                qpos[w, i] = qpos_in[wq, i]
            for i in range(qvel.shape[1]):
                qvel[w, i] = qvel_in[wv, i]
                qacc[w, i] = qacc_in[wa, i]
            for i in range(ctrl.shape[1]):
                ctrl[w, i] = ctrl_in[w, i]

        @wp.kernel
        def store(qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
                  qacc: wp.array2d(dtype=float), qpos_out: wp.array2d(dtype=float),
                  qvel_out: wp.array2d(dtype=float), qacc_out: wp.array2d(dtype=float)):  # fmt: skip
            w = wp.tid()
            for i in range(qpos.shape[1]):
                qpos_out[w, i] = qpos[w, i]
            for i in range(qvel.shape[1]):
                qvel_out[w, i] = qvel[w, i]
                qacc_out[w, i] = qacc[w, i]

        _KERNELS = (load, store)
    return _KERNELS

