"""The study's planner settings per robot kind, chosen on development scenes.

One table, :data:`STUDY`, that ``sim_eval`` (:class:`rmpc_jax.study.config.EvalConfig`)
and the docs read: a flag left out takes the value of the run's robot kind.

* ``pusher``: K = 32, H = 40, RMPC with a cross-entropy search of 3 look-aheads per step,
  the obstacles' motion weighed twice in the reward (docs/results.md, "Development
  scenes").
* ``rccar``: K = 16, H = 12, RMPC with the paper's single draw of K weight vectors, the
  paper's reward (docs/rccar.md, "Development scenes"). A car step at these settings rolls
  out 192 look-ahead control steps, against the pusher's 3 x 32 x 40 = 3840.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class StudySettings:
    """One robot kind's planner settings in a study.

    Attributes:
      samples: K, samples per planning step (``rmpc``, ``mpc``, ``open_loop``).
      horizon: H, look-ahead control steps (``rmpc``, ``mpc``).
      search: ``rmpc``'s search over the weights, ``"cem"`` or ``"sample"``.
      iterations: ``rmpc``'s look-aheads per step (1 for ``"sample"``).
      disturbance: ``rmpc``'s weight of the obstacles' motion in the reward (1: the paper's).
    """

    samples: int
    horizon: int
    search: str
    iterations: int
    disturbance: float


STUDY = {
    "pusher": StudySettings(samples=32, horizon=40, search="cem", iterations=3, disturbance=2.0),
    "rccar": StudySettings(samples=16, horizon=12, search="sample", iterations=1, disturbance=1.0),
}
CEM_ITERATIONS = 3  # rmpc --search cem's look-aheads per step where the robot's table has none


def study_settings(robot: str) -> StudySettings:
    """The :data:`STUDY` settings of robot kind ``robot``.

    Raises:
      ValueError: an unknown robot kind.
    """
    if robot not in STUDY:
        raise ValueError(f"robot: no study settings for {robot!r}; known: {', '.join(STUDY)}")
    return STUDY[robot]
