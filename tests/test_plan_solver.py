"""The planning model's solver settings in a study: ``--plan-solver``, resume keys, the units."""

import jax
import mujoco
import pytest

from rmpc_jax.study import store
from rmpc_jax.study.config import ConfigError, EvalConfig
from rmpc_jax.study.scenes import load_scenes


def test_plan_solver_flag_is_canonical_and_checked():
    assert EvalConfig.from_flags(plan_solver="1, 4, 0.00000001,norefsafe").planner.plan_solver == "1,4,1e-08,norefsafe"
    assert EvalConfig.from_flags(plan_solver="6,10,1e-8").planner.plan_solver is None  # as built
    for bad, match in (("1,4", "--plan-solver: plan_solver: expected"),
                       ("0,4,1e-8", "--plan-solver: plan_solver.iterations"),
                       ("1,4,-1e-8", "--plan-solver: plan_solver.tolerance")):  # fmt: skip
        with pytest.raises(ConfigError, match=match):
            EvalConfig.from_flags(plan_solver=bad)


def test_runs_resume_only_with_their_plan_solver(tmp_path):
    """A run of other planning-solver settings is not resumed; one written before the key ran as built."""
    old = {k: v for k, v in EvalConfig.from_flags(backend="c").to_json().items() if k != "plan_solver"}
    assert store.saved_flags(old)["plan_solver"] is None
    store.check_resume(old, EvalConfig.from_flags(backend="c").to_json(), tmp_path)
    with pytest.raises(ValueError, match="--plan-solver was None, now '3,10,1e-08'"):
        store.check_resume(old, EvalConfig.from_flags(backend="c", plan_solver="3,10,1e-8").to_json(), tmp_path)
    new = EvalConfig.from_flags(backend="c", plan_solver="3,10,1e-8").to_json()
    store.check_resume(new, EvalConfig.from_flags(backend="c", plan_solver="3,10,1e-08").to_json(), tmp_path)


@pytest.mark.slow
def test_a_units_planning_model_takes_the_plan_solver():
    """The study's scenes compile with the flag's planning model; the world keeps its solver."""
    from rmpc_jax.study.units import unit_episodes

    cfg = EvalConfig.from_flags(scene_seeds=(0,), methods=("rmp",), world="perturbed", perception=False,
                     steps=2, backend="c", plan_solver="3,5,1e-6,norefsafe")  # fmt: skip
    items = load_scenes(cfg)
    compiled = {}
    rows = list(unit_episodes(cfg, "rmp", items, items, jax.devices()[:1], compiled=compiled))
    assert len(rows) == 1
    plan, world = compiled[0].plan_mj_model.opt, compiled[0].mj_model.opt
    refsafe = int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    assert (plan.iterations, plan.ls_iterations, plan.tolerance) == (3, 5, 1e-6)
    assert plan.disableflags & refsafe and not world.disableflags & refsafe
    assert (world.iterations, world.ls_iterations) == (6, 10)
