"""Host worlds for closed-loop evaluation beyond the planning model.

:class:`PerturbedWorld` is the real-robot proxy of the evaluation: C MuJoCo, objects on
free joints standing on a floor with their full 3D shapes (they can tip), object friction
and mass drawn within +-30% of nominal. The planner keeps planning in MJX with nominal
parameters on planar joints; it observes the world through :meth:`PerturbedWorld.observe`
with pose noise (sigma 5 mm and 2 degrees), i.e. its scene is rebuilt every control step
from noisy object poses.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import mujoco
import numpy as np

from rmpc_jax.planners.base import Observation
from rmpc_jax.scene import TIMESTEP, CompiledScene, initial_qpos

PERTURBATION = 0.3  # relative range of friction and mass
POS_NOISE = 0.005  # m
YAW_NOISE = float(np.deg2rad(2.0))  # rad


_BAD_STATE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class PerturbedWorld:
    """C MuJoCo world with perturbed physics and noisy observations.

    Args:
      compiled: the planner's compiled scene (nominal model, planar layout).
      rng: ``numpy.random.Generator`` for the perturbation and the observation noise.
      substeps: planner control substeps (the world runs 4x finer steps for the 3D contacts).
      noise: whether observations carry pose noise.

    Attributes:
      resets: how often since :meth:`reset` C MuJoCo found the state unstable (a
        non-finite or huge ``qpos``/``qvel``/``qacc``, e.g. a tipped object wedged under the
        bumper) and reset it; episodes with ``resets > 0`` are not physical after that step
        and are flagged by ``experiments.sim_eval`` (``world_resets``).
    """

    def __init__(self, compiled: CompiledScene, rng: np.random.Generator, substeps: int,
                 noise: bool = True):
        self.compiled = compiled
        self.rng = rng
        self.noise = noise
        self.model = mujoco.MjModel.from_xml_string(compiled.scene.to_mjcf("free"))
        self.steps_per_control = int(round(substeps * TIMESTEP / self.model.opt.timestep))
        n = compiled.num_objects
        self.bodies = [self.model.body(f"obj{k}").id for k in range(n)]
        geoms = [self.model.geom(f"obj{k}_geom").id for k in range(n)]
        for b, g in zip(self.bodies, geoms):
            f = rng.uniform(1 - PERTURBATION, 1 + PERTURBATION)
            m = rng.uniform(1 - PERTURBATION, 1 + PERTURBATION)
            self.model.geom_friction[g, 0] *= f
            self.model.body_mass[b] *= m
            self.model.body_inertia[b] *= m
        self.jnt = [self.model.joint(f"obj{k}_free") for k in range(n)]
        self.nr = compiled.robot.nq
        self.data = mujoco.MjData(self.model)
        self.resets = 0

    def reset(self) -> Observation:
        """Back to the scene's initial state; returns the (noisy) observation."""
        mujoco.mj_resetData(self.model, self.data)
        self.resets = 0
        self.data.qpos[:] = initial_qpos(self.compiled.scene, "free")
        mujoco.mj_forward(self.model, self.data)
        return self.observe()

    def planar_qpos(self) -> np.ndarray:
        """True state in the planner's planar layout (nq,): robot, then (x, y, yaw) per object."""
        q = [self.data.qpos[: self.nr]]
        for j in self.jnt:
            a = j.qposadr[0]
            p = self.data.qpos[a : a + 7]
            q.append(np.array([p[0], p[1], _yaw(p[3:7])]))
        return np.concatenate(q)

    def planar_qvel(self) -> np.ndarray:
        """True planar velocities (nv,) in the planner's layout."""
        v = [self.data.qvel[: self.nr]]
        for j in self.jnt:
            a = j.dofadr[0]
            d = self.data.qvel[a : a + 6]
            v.append(np.array([d[0], d[1], d[5]]))
        return np.concatenate(v)

    def observe(self) -> Observation:
        """The planner's view: planar state with pose noise on the objects."""
        q = self.planar_qpos().copy()
        if self.noise:
            oq = self.compiled.object_qpos
            q[oq[:, :2]] += self.rng.normal(0, POS_NOISE, oq[:, :2].shape)
            q[oq[:, 2]] += self.rng.normal(0, YAW_NOISE, oq[:, 2].shape)
        return Observation(jnp.asarray(q, jnp.float32), jnp.asarray(self.planar_qvel(), jnp.float32))

    def step(self, ctrl) -> Observation:
        """Apply ``ctrl`` for one control step."""
        self.data.ctrl[:] = np.asarray(ctrl)
        for _ in range(self.steps_per_control):
            mujoco.mj_step(self.model, self.data)
            w = self.data.warning
            if any(w[k].number for k in _BAD_STATE):
                # MuJoCo found a non-finite or huge state and reset mjData to the model's
                # defaults; the episode's trajectory is no longer physical from here on.
                self.resets += 1
                for k in _BAD_STATE:
                    w[k].number = 0
        return self.observe()

    def tipped(self) -> np.ndarray:
        """(N,) whether each object's up axis has tilted more than 30 degrees from upright."""
        out = []
        for b in self.bodies:
            z = self.data.xmat[b].reshape(3, 3)[:, 2]
            out.append(abs(z[2]) < math.cos(math.radians(30)))
        return np.array(out)
