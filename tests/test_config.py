"""The study's config: its three groups, their checks, the one defaulting rule, the flat form."""

import json
import pathlib

import pytest

from experiments import sim_eval
from rmpc_jax.planners.defaults import STUDY, planner_defaults
from rmpc_jax.study import store
from rmpc_jax.study.config import (
    FLAGS,
    ConfigError,
    EvalConfig,
    PlannerConfig,
    RunConfig,
    WorldConfig,
)

# A run folder written before the config had groups (and before --tie-break existed).
OLD_RUN = pathlib.Path(__file__).parent.parent / "docs/results/push_plan_dev/clear16_rmpc_soft"


@pytest.mark.parametrize(
    "group, kw, flag",
    [
        (WorldConfig, {"robot": "tank"}, "--robot"),
        (WorldConfig, {"steps": 0}, "--steps"),
        (WorldConfig, {"seed": -1}, "--seed"),
        (WorldConfig, {"scene_seeds": (1, 2), "scenes": 3}, "--scenes"),
        (WorldConfig, {"perception": True}, "--perception"),
        (WorldConfig, {"table_friction": "ice"}, "--table-friction"),
        (PlannerConfig, {"samples": 0}, "--samples"),
        (PlannerConfig, {"methods": ("mppi",)}, "--methods"),
        (PlannerConfig, {"search": "sample", "iterations": 3}, "--iterations"),
        (PlannerConfig, {"samples": 4, "elites": 5}, "--elites"),
        (PlannerConfig, {"search": "cem", "tie_break": True}, "--tie-break"),
        (PlannerConfig, {"hold": -0.01}, "--hold"),
        (PlannerConfig, {"reposition": True}, "--reposition"),
        (PlannerConfig, {"push_plan": True, "reposition": "yes"}, "--reposition"),
        (PlannerConfig, {"search": "cem", "hold": 0.01}, "--hold"),
        (PlannerConfig, {"pose_approach": False, "escape_after": 5}, "--escape-after"),
        (PlannerConfig, {"plan_solver": "1,4"}, "--plan-solver"),
        (PlannerConfig, {"lookahead_substeps": 0}, "--lookahead-substeps"),
        (RunConfig, {"workers": 0}, "--workers"),
        (RunConfig, {"part": (2, 1)}, "--part"),
        (RunConfig, {"fail_fast": True}, "--fail-fast"),
        (RunConfig, {"cluster": "ray", "workers": 2}, "--workers"),
    ],
)
def test_each_group_checks_its_fields_naming_the_flag(group, kw, flag):
    with pytest.raises(ConfigError, match="^" + flag):
        group(**kw)
    with pytest.raises(ConfigError, match="^" + flag):  # the same check from the flat flags
        EvalConfig.from_flags(**kw)


@pytest.mark.parametrize(
    "groups, flag",
    [
        ({"planner": PlannerConfig(search="sample", escape_after=50)}, "--escape-after"),  # a pusher
        ({"planner": PlannerConfig(escape_after=50)}, "--escape-after"),  # the pusher's search: cem
        ({"planner": PlannerConfig(pose_approach=True)}, "--pose-approach"),
        ({"planner": PlannerConfig(elites=40)}, "--elites"),  # the pusher's K is 32
    ],
)  # fmt: skip
def test_checks_across_groups_name_the_flag(groups, flag):
    with pytest.raises(ConfigError, match="^" + flag):
        EvalConfig(**groups)


def test_the_planners_checks_see_the_robots_settings():
    """A setting left to the robot is checked once filled: the car's search is "sample"."""
    assert EvalConfig(world=WorldConfig(robot="rccar"), planner=PlannerConfig(tie_break=True)).planner.tie_break
    with pytest.raises(ConfigError, match="^--tie-break: only for rmpc with --search sample"):
        EvalConfig(planner=PlannerConfig(tie_break=True))  # the pusher's: "cem"
    assert EvalConfig(world=WorldConfig(robot="rccar"), planner=PlannerConfig(hold=0.005)).planner.hold == 0.005
    with pytest.raises(ConfigError, match="^--hold: only for rmpc with --search sample"):
        EvalConfig(planner=PlannerConfig(hold=0.005))


def test_warp_is_checked_against_the_runs_batch(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "warp" else real(name, *a))
    with pytest.raises(ConfigError, match="^--backend: 'warp' steps one scene's model per call"):
        EvalConfig(planner=PlannerConfig(backend="warp"), run=RunConfig(batch=2))


@pytest.mark.parametrize("robot", sorted(STUDY))
@pytest.mark.parametrize("given", [{}, {"search": "sample"}, {"search": "cem"}, {"samples": 8},
                                   {"pose_approach": False}, {"search": "sample", "escape_after": 0}])  # fmt: skip
def test_the_planner_is_filled_by_the_one_rule(robot, given):
    """EvalConfig fills its planner as make_planner does: planner_defaults, the escape 0 where none."""
    cfg = EvalConfig(world=WorldConfig(robot=robot), planner=PlannerConfig(**given))
    rule = planner_defaults(robot, "rmpc", given, given.get("pose_approach") is not False)
    filled = {k: getattr(cfg.planner, k) for k in ("samples", "horizon", "search", "iterations",
                                                   "disturbance", "escape_after")}  # fmt: skip
    expected = {"escape_after": 0, **{k: v for k, v in given.items() if k != "pose_approach"}, **rule}
    assert filled == expected
    assert PlannerConfig(**given).samples == given.get("samples")  # alone, a group fills nothing


def test_flat_flags_round_trip_and_are_the_command_lines():
    cfg = EvalConfig.from_flags(robot="rccar", scene_seeds=[3, 1], samples=8, batch=0, out="x")
    flags = cfg.to_flags()
    assert tuple(flags) == FLAGS
    assert (cfg.world.scene_seeds, cfg.planner.samples, cfg.run.batch) == ((3, 1), 8, 0)
    assert cfg.run.out == pathlib.Path("x") and not cfg.world.quick
    assert EvalConfig.from_flags(**{k: v for k, v in flags.items() if k != "quick"}) == cfg
    assert cfg.replace(batch=2) == EvalConfig.from_flags(robot="rccar", scene_seeds=[3, 1], samples=8,
                                                         batch=2, out="x")  # fmt: skip
    parsed = vars(sim_eval.build_parser().parse_args([]))
    assert set(parsed) - {"deterministic"} == set(FLAGS) - {"quick"}
    with pytest.raises(TypeError, match="unknown flag 'quick'"):
        EvalConfig.from_flags(quick=True)
    with pytest.raises(TypeError, match="unknown flag 'sample'"):
        EvalConfig.from_flags(sample=8)


def test_a_run_written_before_the_groups_reads_back_as_it_was_saved():
    """An old config.json: the flat flags give it back key for key, and --resume accepts it."""
    saved = json.loads((OLD_RUN / store.CONFIG).read_text())
    assert "tie_break" not in saved  # older than the flag: it takes LEGACY_FLAGS' value
    flags = {**store.LEGACY_FLAGS, **{k: saved[k] for k in FLAGS if k in saved and k != "quick"}}
    again = json.loads(json.dumps(EvalConfig.from_flags(**flags).to_json()))
    assert {k: again[k] for k in saved if k in again} == {k: saved[k] for k in saved if k in again}
    assert set(saved) - set(again) == {"code", "code_history", "hosts"}
    resumed, _ = sim_eval.parse_args(["--resume", str(OLD_RUN)])
    assert resumed.run.resume == OLD_RUN
    store.check_resume(saved, resumed.to_json(), OLD_RUN)
