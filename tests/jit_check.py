"""A check shared by the planner tests: a jitted planner step compiles once per template."""

import jax
import numpy as np

from rmpc_jax.planners import Observation, observe, scene_params


def assert_step_compiles_once(planner, scenes, steps: int = 2, check_state=None) -> None:
    """Jit ``planner``'s ``init`` and ``step``, run ``steps`` steps on each of ``scenes``.

    Asserts every action is finite of shape (4,), ``check_state(state)`` after each step
    (when given), that ``step`` traced once and that it holds one executable.

    Args:
      planner: a :class:`rmpc_jax.planners.Planner` built on ``scenes[0]``.
      scenes: compiled scenes of the planner's template.
      steps: steps per scene; each moves the observation by 1 mm.
      check_state: extra assertions on the planner state.
    """
    traces = []

    def step(state, obs):
        traces.append(1)
        return planner.step(state, obs)

    step, init = jax.jit(step), jax.jit(planner.init)  # init places the state as step returns it
    for c in scenes:
        state = init(jax.random.PRNGKey(0), scene_params(c))
        obs = observe(c)
        for _ in range(steps):
            u, state = step(state, obs)
            assert np.asarray(u).shape == (4,) and np.all(np.isfinite(np.asarray(u)))
            if check_state is not None:
                check_state(state)
            obs = Observation(obs.qpos + 1e-3, obs.qvel)
    assert len(traces) == 1, "the step retraced"
    assert step._cache_size() == 1, "the step compiled a second executable"
