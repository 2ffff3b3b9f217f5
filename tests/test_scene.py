"""Scene schema, validation, MJCF and MJX compilation, against C MuJoCo."""

import copy
import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scene_dicts import make_scene

from rmpc_jax import library
from rmpc_jax.physics.mjx import mjx_step
from rmpc_jax.scene import (
    HELDOUT_SEED_START,
    LS_ITERATIONS,
    SOLVER_ITERATIONS,
    WARP_WORLDS,
    Scene,
    compile_scene,
    initial_qpos,
    random_scene,
    scene_mjcf,
)

# MJX runs in float32; C MuJoCo in float64. Over 100 contact-rich steps the two drift by
# float32 round-off amplified through the contact solver; 2 mm is well below anything that
# changes a push outcome (the goal tolerance is 50 mm, collision events 2 mm per 0.1 s).
_PHYSICS_TOL = 2e-3

EXAMPLE = {
    "version": 1,
    "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
    "robot": {"kind": "pusher", "x": -0.8, "y": 0.0, "yaw": 0.0},
    "objects": [
        {"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.3},
        {"category": "box", "size": [0.1, 0.06, 0.12], "x": 0.4, "y": 0.3, "yaw": 0.0, "mass": 0.2},
    ],
    "target": 0,
    "goal": {"x": 0.6, "y": 0.4, "tolerance": 0.05},
}


def push_scene(obstacle: bool = False) -> Scene:
    """Pusher behind a sugar box, pushing along +x."""
    objects = [{"category": "wood_block", "x": 0.0, "y": 0.0, "yaw": 0.0}]
    if obstacle:
        objects.append({"category": "tomato_soup_can", "x": 0.3, "y": 0.0, "yaw": 0.0})
    return make_scene("pusher", (-0.1, 0.0, 0.0), objects, goal=(0.5, 0.0))


def test_example_round_trip():
    s = Scene.from_json(json.dumps(EXAMPLE))
    assert Scene.from_json(s.to_json()) == s
    assert json.loads(s.to_json()) == EXAMPLE


def test_random_scene_round_trip_and_determinism():
    for seed in (0, 1, 2, HELDOUT_SEED_START):
        a, b = random_scene(seed), random_scene(seed)
        assert a == b
        assert a.to_json() == b.to_json()
        assert Scene.from_json(a.to_json()) == a
    assert random_scene(0) != random_scene(1)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_random_scene_valid_and_sized(n):
    s = random_scene(7, num_objects=n)
    assert len(s.objects) == n
    s.validate()
    d = np.hypot(s.objects[0].x - s.goal.x, s.objects[0].y - s.goal.y)
    assert 0.3 <= d <= 0.55


def _bad(mutate, match):
    raw = copy.deepcopy(EXAMPLE)
    mutate(raw)
    with pytest.raises(ValueError, match=match):
        Scene.from_json(json.dumps(raw))


def test_malformed_json():
    with pytest.raises(ValueError, match="malformed JSON"):
        Scene.from_json('{"version": 1,')


@pytest.mark.parametrize(
    "path,match",
    [
        (("goal",), r"scene\.goal: missing"),
        (("robot", "x"), r"scene\.robot\.x: missing"),
        (("objects", 1, "size"), r"scene\.objects\[1\]\.size: missing"),
        (("objects", 0, "category"), r"scene\.objects\[0\]\.category: missing"),
    ],
)
def test_missing_field(path, match):
    def mutate(raw):
        node = raw
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]

    _bad(mutate, match)


def test_unknown_category():
    _bad(
        lambda r: r["objects"][0].update(category="mugg"),
        r"scene\.objects\[0\]\.category: unknown 'mugg'; known: .*cracker_box",
    )


def test_unknown_robot_kind():
    _bad(lambda r: r["robot"].update(kind="drone"), r"scene\.robot\.kind: unknown 'drone'")


def test_non_finite_number():
    # json.dumps writes NaN/Infinity literals, which Python's json accepts on reading.
    _bad(lambda r: r["objects"][1].update(x=float("nan")), r"scene\.objects\[1\]\.x: not finite")
    _bad(lambda r: r["goal"].update(y=float("inf")), r"scene\.goal\.y: not finite")


def test_wrong_type():
    _bad(lambda r: r["objects"][0].update(yaw="0.3"), r"scene\.objects\[0\]\.yaw: expected a number")


def test_overlapping_objects():
    _bad(lambda r: r["objects"][1].update(x=0.05, y=0.02), r"scene\.objects\[0\]: overlaps scene\.objects\[1\]")


def test_robot_overlapping_object():
    _bad(lambda r: r["robot"].update(x=0.0), r"scene\.robot: overlaps scene\.objects\[0\]")


def test_object_outside_workspace():
    _bad(lambda r: r["objects"][1].update(x=0.99), r"scene\.objects\[1\]: footprint lies outside")


def test_goal_outside_workspace():
    _bad(lambda r: r["goal"].update(x=1.5), r"scene\.goal: .* outside the workspace")


def test_target_out_of_range():
    _bad(lambda r: r.update(target=2), r"scene\.target: index 2 out of range for 2 objects")


def test_unsupported_mjx_pair():
    # An exact cylinder against the box bumper has no MJX collision function.
    _bad(
        lambda r: r["objects"].append(
            {"category": "tomato_soup_can", "x": -0.4, "y": -0.5, "collision": "primitive"}
        ),
        r"scene\.objects\[2\]\.collision: MJX cannot collide cylinder with box",
    )


def test_deeply_nested_json():
    # Deeper than Python's recursion limit: json.loads itself gives up.
    deep = "[" * 100_000 + "]" * 100_000
    text = json.dumps(EXAMPLE).replace('"yaw": 0.3', f'"yaw": {deep}')
    with pytest.raises(ValueError, match=r"^scene: malformed JSON: nested too deeply to parse$"):
        Scene.from_json(text)
    with pytest.raises(ValueError, match="nested too deeply"):
        Scene.from_json(deep)


def test_deeply_nested_dict():
    # Deep enough that printing the value in a field's message would exceed the recursion limit.
    deep: list = []
    for _ in range(10_000):
        deep = [deep]
    raw = copy.deepcopy(EXAMPLE)
    raw["objects"][0]["rest"] = deep
    with pytest.raises(ValueError, match=r"^scene\.objects\[0\]\.rest: nested deeper than 32 "):
        Scene.from_dict(raw)
    raw = copy.deepcopy(EXAMPLE)
    raw["workspace"]["x"] = [[[[0.0]]], 1.0]  # nested, not too deep: the field check names it
    with pytest.raises(ValueError, match=r"^scene\.workspace\.x\.0: expected a number"):
        Scene.from_dict(raw)


def test_unknown_field():
    _bad(lambda r: r["objects"][0].update(colour="red"), r"scene\.objects\[0\]\.colour: unknown field")


def test_side_rest_round_trip_and_footprint():
    raw = copy.deepcopy(EXAMPLE)
    raw["objects"][1] = {"category": "tomato_soup_can", "x": 0.4, "y": 0.3, "rest": "side"}
    s = Scene.from_dict(raw)
    assert Scene.from_json(s.to_json()) == s
    fp = s.objects[1].footprint
    assert fp.kind == "box" and fp.half == pytest.approx((0.033, 0.0505))
    mujoco.MjModel.from_xml_string(scene_mjcf(s, "free"))


def test_mjcf_loads_and_saves(tmp_path):
    s = random_scene(3, num_objects=6)
    for world in ("planar", "free"):
        path = tmp_path / f"{world}.xml"
        path.write_text(scene_mjcf(s, world))
        m = mujoco.MjModel.from_xml_path(str(path))
        assert m.nbody == 2 + len(s.objects)


def _open_loop_push(scene: Scene, world: str, vel, seconds: float = 2.0,
                    table_friction: str = "axes") -> np.ndarray:  # fmt: skip
    """The target's planar pose (x, y, yaw) after driving the pusher at ``vel`` in C MuJoCo."""
    m = mujoco.MjModel.from_xml_string(scene_mjcf(scene, world, table_friction=table_friction))
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(scene, world)
    d.ctrl[:] = vel
    mujoco.mj_forward(m, d)
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
    if world == "planar":
        return d.qpos[2:5].copy()
    w, x, y, z = d.qpos[5:9]
    return np.array([d.qpos[2], d.qpos[3], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])


def _one_object(category: str, friction: float | None = None) -> Scene:
    obj = {"category": category, "x": 0.0, "y": 0.0, "yaw": 0.0}
    if friction is not None:
        obj["friction"] = friction
    return Scene.from_dict({
        "version": 1, "workspace": {"x": [-0.6, 0.6], "y": [-0.45, 0.45]},
        "robot": {"kind": "pusher", "x": -0.2, "y": 0.0, "yaw": 0.0}, "objects": [obj],
        "target": 0, "goal": {"x": 0.4, "y": 0.0, "tolerance": 0.05},
    })  # fmt: skip


@pytest.mark.parametrize("category", ["cracker_box", "sugar_box", "master_chef_can"])
def test_free_world_push_matches_the_planar_model_along_the_push(category):
    # The same 2 s straight push at 0.25 m/s: the 3D world (free joints, floor contact) and
    # the planar model (frictionloss) move the object within 1.5 cm of each other, about 0.33 m.
    s = _one_object(category)
    planar = _open_loop_push(s, "planar", (0.25, 0.0))
    free = _open_loop_push(s, "free", (0.25, 0.0))
    assert planar[0] > 0.3
    assert abs(free[0] - planar[0]) < 0.015
    assert abs(free[1] - planar[1]) < 0.01


def test_free_world_floor_contact_takes_the_objects_friction():
    # The floor's friction is 1 and MuJoCo combines equal-priority frictions by their
    # maximum: without the objects' priority every object would slide at friction 1.
    s = _one_object("sugar_box")
    m = mujoco.MjModel.from_xml_string(scene_mjcf(s, "free"))
    floor, obj = m.geom("table").id, m.geom("obj0_geom").id
    assert m.geom_priority[obj] > m.geom_priority[floor]
    assert m.geom_priority[m.geom("robot_bumper").id] == m.geom_priority[obj]
    slippery = _open_loop_push(_one_object("sugar_box", 0.3), "free", (0.25, 0.0))
    sticky = _open_loop_push(_one_object("sugar_box", 0.8), "free", (0.25, 0.0))
    # More friction: the object stops sooner after each contact, as in the planar model.
    assert slippery[0] - sticky[0] > 0.04


def test_qpos_is_world_pose():
    s = random_scene(5, num_objects=4)
    c = compile_scene(s)
    posed = mujoco.MjModel.from_xml_string(scene_mjcf(s, "planar"))
    d = mujoco.MjData(posed)
    mujoco.mj_forward(posed, d)
    np.testing.assert_allclose(d.qpos, c.qpos0(), atol=1e-9)
    for k, i in enumerate(c.order):
        o = s.objects[i]
        np.testing.assert_allclose(d.qpos[c.object_qpos[k]], [o.x, o.y, o.yaw], atol=1e-9)
        body = posed.body(f"obj{k}").id
        np.testing.assert_allclose(d.xpos[body][:2], [o.x, o.y], atol=1e-9)
        yaw = np.arctan2(d.xmat[body][3], d.xmat[body][0])
        assert np.isclose(np.cos(yaw - o.yaw), 1.0)


def test_library_meshes_are_small_and_shipped():
    assert len(library.LIBRARY) >= 10
    for name, c in library.LIBRARY.items():
        if c.shape in ("can", "bottle"):
            v = library.mesh_vertices(name)
            assert len(v) <= 32
            # The shipped file matches the deterministic generator.
            gen = library.mesh_for(c.shape, c.dims).vertices
            np.testing.assert_allclose(np.sort(v, axis=0), np.sort(gen, axis=0), atol=1e-6)


def _step_c(m, d, ctrl, n):
    out = []
    for _ in range(n):
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        out.append(d.qpos.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def mjx_step_n():
    """A jitted MJX rollout of fixed controls, shared by the tests below."""
    traces = []

    def roll(m, d, ctrl):
        traces.append(1)

        def body(d, _):
            d = mjx_step(m, d.replace(ctrl=ctrl))
            return d, d.qpos

        return jax.lax.scan(body, d, None, length=100)[1]

    return jax.jit(roll), traces


def test_mjx_matches_c_mujoco_while_pushing(mjx_step_n):
    roll, _ = mjx_step_n
    c = compile_scene(push_scene(obstacle=True))
    ctrl = np.array([0.25, 0.0])
    ref = _step_c(c.mj_model, c.new_data(), ctrl, 100)
    got = np.asarray(roll(c.mjx_model, c.mjx_data, jnp.asarray(ctrl, jnp.float32)))
    # The push really happens: the block moved by more than 10 cm in both engines.
    assert ref[-1, c.object_qpos[0, 0]] > 0.1
    err = np.abs(got - ref)
    assert err.max() < _PHYSICS_TOL, f"max |MJX - C| = {err.max():.2e}"


def test_isotropic_table_friction_in_mjx_matches_c_mujoco(mjx_step_n):
    """The friction tendons of table_friction="isotropic" step in MJX as in C MuJoCo."""
    roll, _ = mjx_step_n
    # No obstacle: a diagonal push grazes the can, a contact that parts MJX and C by cm.
    c = compile_scene(push_scene(), table_friction="isotropic")
    assert c.mj_model.ntendon == 4 and c.table_friction == "isotropic"
    ctrl = np.array([0.25, 0.06])  # diagonal: the tendons slide the block sideways
    ref = _step_c(c.mj_model, c.new_data(), ctrl, 100)
    got = np.asarray(roll(c.mjx_model, c.mjx_data, jnp.asarray(ctrl, jnp.float32)))
    assert ref[-1, c.object_qpos[0, 1]] > 0.02
    err = np.abs(got - ref)
    assert err.max() < 1.5 * _PHYSICS_TOL, f"max |MJX - C| = {err.max():.2e}"


def test_isotropic_table_friction_slides_like_the_3d_world():
    """Under a diagonal push the 3D world slides a box sideways; "axes" holds it, "isotropic" not."""
    s = _one_object("sugar_box")
    free = _open_loop_push(s, "free", (0.25, 0.06))
    axes = _open_loop_push(s, "planar", (0.25, 0.06))
    iso = _open_loop_push(s, "planar", (0.25, 0.06), table_friction="isotropic")
    assert free[1] > 0.03 and axes[1] < 0.015  # measured 0.044 and 0.008 m
    assert abs(iso[1] - free[1]) < 0.03 and abs(iso[2] - free[2]) < abs(axes[2] - free[2])
    straight = _open_loop_push(s, "planar", (0.25, 0.0), table_friction="isotropic")
    np.testing.assert_allclose(straight, _open_loop_push(s, "planar", (0.25, 0.0)), atol=5e-3)


def test_pushed_object_stops_when_push_stops():
    c = compile_scene(push_scene())
    d = c.new_data()
    _step_c(c.mj_model, d, np.array([0.25, 0.0]), 50)
    x_stop = d.qpos[c.object_qpos[0, 0]]
    # The robot retreats; the block must come to rest within 0.1 s on table friction.
    q = _step_c(c.mj_model, d, np.array([-0.1, 0.0]), 50)
    assert abs(q[5, c.object_qpos[0, 0]] - q[-1, c.object_qpos[0, 0]]) < 1e-4
    assert q[-1, c.object_qpos[0, 0]] - x_stop < 0.02


def test_low_solver_iterations_match_converged_solve():
    """The measured reason for 4 Newton iterations: outcomes match a 100-iteration solve."""
    c = compile_scene(push_scene(obstacle=True))
    ctrl = np.array([0.25, 0.05])
    low = _step_c(c.mj_model, c.new_data(), ctrl, 100)
    m_hi = mujoco.MjModel.from_xml_string(scene_mjcf(c.scene, "planar", visual=False))
    m_hi.opt.iterations, m_hi.opt.ls_iterations, m_hi.opt.tolerance = 100, 50, 1e-12
    high = _step_c(m_hi, mujoco.MjData(m_hi), ctrl, 100)
    # Compare poses as the reward does: yaw weighted by the footprint radius (arc length).
    w = np.ones(c.mj_model.nq)
    w[c.object_qpos[:, 2]] = np.asarray(c.arrays.radii)
    assert np.abs((low - high) * w).max() < 1e-3


def test_no_recompile_across_random_scenes_of_one_template(mjx_step_n):
    roll, traces = mjx_step_n
    first, seed, scenes = None, HELDOUT_SEED_START, []
    while len(scenes) < 3:  # different categories, poses and goals, same template
        s = random_scene(seed, num_objects=3)
        seed += 1
        first = first or s.template_key()
        if s.template_key() == first:
            scenes.append(s)
    assert len({tuple(o.category for o in s.objects) for s in scenes}) > 1
    ctrl = jnp.array([0.2, 0.0], jnp.float32)
    compiled = [compile_scene(s) for s in scenes]
    # Static model data (e.g. unused mesh assets of cans of other categories) would retrace.
    treedefs = [jax.tree_util.tree_structure(c.mjx_model) for c in compiled]
    assert all(t == treedefs[0] for t in treedefs)
    roll(compiled[0].mjx_model, compiled[0].mjx_data, ctrl)
    n = len(traces)
    for c in compiled[1:]:
        roll(c.mjx_model, c.mjx_data, ctrl)
    assert len(traces) == n


def test_no_recompile_across_scenes_of_one_template(mjx_step_n):
    roll, traces = mjx_step_n
    base = push_scene(obstacle=True)
    raw = base.to_dict()
    raw["objects"][0].update(x=0.05, y=0.1, yaw=0.4)
    raw["objects"][1].update(x=0.35, y=-0.1)
    raw["goal"].update(x=0.6, y=-0.2)
    other = Scene.from_dict(raw)
    assert other.template_key() == base.template_key()
    ctrl = jnp.array([0.2, 0.0], jnp.float32)
    c1, c2 = compile_scene(base), compile_scene(other)
    before = len(traces)
    roll(c1.mjx_model, c1.mjx_data, ctrl)
    after_first = len(traces)
    roll(c2.mjx_model, c2.mjx_data, ctrl)
    assert len(traces) == after_first <= before + 1


def _chain_scene(chained: bool) -> Scene:
    """A wood block pushed into a soup can; a second can behind the first, or out of the way."""
    second = (0.31, 0.0) if chained else (0.3, 0.4)
    d = push_scene().to_dict()
    d["objects"] = [
        {"category": "wood_block", "x": 0.0, "y": 0.0, "yaw": 0.0},
        {"category": "tomato_soup_can", "x": 0.12, "y": 0.0, "yaw": 0.0},
        {"category": "tomato_soup_can", "x": second[0], "y": second[1], "yaw": 0.0},
    ]
    return Scene.from_dict(d)


@pytest.mark.parametrize("chained", [False, True])
def test_pruned_lookahead_model_against_c_mujoco(mjx_step_n, chained):
    """The pruned look-ahead model (no obstacle-obstacle pairs) against C MuJoCo with all pairs.

    Same controls (push +x at 0.25 m/s for 2 s). Where the pushed obstacle touches no other
    obstacle the outcomes agree to the MJX-vs-C tolerance; in a chain push the second can is
    left behind in the pruned model (the first passes through it), which is why pruning is
    opt-in (``compile_scene(prune_obstacle_pairs=True)``, ``sim_eval --prune-pairs``).
    """
    roll, _ = mjx_step_n
    c = compile_scene(_chain_scene(chained), prune_obstacle_pairs=True)
    assert c.plan_model.npair == c.mj_model.npair - 1  # the one obstacle-obstacle pair
    ctrl = np.array([0.25, 0.0])
    ref = _step_c(c.mj_model, c.new_data(), ctrl, 100)
    got = np.asarray(roll(c.plan_model, c.plan_data, jnp.asarray(ctrl, jnp.float32)))
    can1, can2 = c.object_qpos[1, 0], c.object_qpos[2, 0]
    assert ref[-1, can1] - ref[0, can1] > 0.1  # the target really pushes the first can
    if not chained:
        err = np.abs(got - ref)
        assert err.max() < _PHYSICS_TOL, f"max |pruned MJX - C| = {err.max():.2e}"
    else:
        # When the first can has pushed the second 2 cm in C MuJoCo (the target itself is
        # still a can's width behind it), the pruned model has left the second can in place.
        moved = ref[:, can2] - ref[0, can2]
        assert moved[-1] > 0.05
        t = int(np.argmax(moved > 0.02))
        assert abs(got[t, can2] - got[0, can2]) < 1e-3, (t, got[t, can2] - got[0, can2])


def test_physics_impl_is_checked():
    scene = random_scene(0, num_objects=2)
    with pytest.raises(ValueError, match=r"^impl: unknown 'cpp'; known: jax, warp$"):
        compile_scene(scene, impl="cpp")
    try:
        import warp  # noqa: F401
    except ImportError:  # without the warp extra the Warp backend names its install
        with pytest.raises(ValueError, match=r"^impl: 'warp' is not available .*rmpc_jax\[warp\]"):
            compile_scene(scene, impl="warp")
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=r"^warp_worlds: must be an integer >= 1"):
            compile_scene(scene, impl="warp", warp_worlds=bad)


def test_warp_contact_buffer_holds_every_world():
    """MJX-Warp's one contact buffer is shared by a vmapped call's worlds: sized for all."""
    pytest.importorskip("warp", reason="the warp extra (pip install 'rmpc_jax[warp]')")
    scene = random_scene(0, num_objects=2)
    one = compile_scene(scene, impl="warp", warp_worlds=1).mjx_data._impl.naconmax
    assert one > 0
    assert compile_scene(scene, impl="warp", warp_worlds=64).mjx_data._impl.naconmax == 64 * one
    assert compile_scene(scene, impl="warp").mjx_data._impl.naconmax == WARP_WORLDS * one


# sha256 of the pusher family's scenes (Scene.to_json(indent=None), concatenated) for seeds
# 0..20 with 3 and 5 objects and the 500 held-out seeds with 3 (the study's), as drawn before
# the car got its floor family: the pusher's scenes must never change.
_TABLE_FAMILY_SHA256 = "7fa9b7382f3a124655be3608cd3366c246886152aa366f7376f4290a177d3d64"
# The same for the car on the table (family="table", seeds 0..20, 3 objects): the car's
# scenes of the first car study.
_CAR_TABLE_SHA256 = "9cc854d3f27e917cef5083e575bee0a7e1c7074fca1eed4dfd81b521725e2e6d"
# The car's floor family (seeds 0..20 with 3 and 5 objects, the 500 held-out seeds with 3):
# the scenes of the car's 500-scene studies (commit 9e0cf5d, before the two families'
# obstacle loops became random.place_obstacles).
_CAR_FLOOR_SHA256 = "30053d8e59d65685d6f562659f8823b6f590ccaa5238f848144d3be6b3e2d318"


def test_pusher_scene_family_is_unchanged():
    import hashlib

    from rmpc_jax.scene import HELDOUT_SEEDS

    h = hashlib.sha256()
    for n in (3, 5):
        for seed in range(21):
            h.update(random_scene(seed, num_objects=n).to_json(indent=None).encode())
    for seed in HELDOUT_SEEDS:
        h.update(random_scene(seed, num_objects=3).to_json(indent=None).encode())
    assert h.hexdigest() == _TABLE_FAMILY_SHA256
    h = hashlib.sha256()
    for seed in range(21):
        s = random_scene(seed, num_objects=3, robot="rccar", family="table")
        h.update(s.to_json(indent=None).encode())
    assert h.hexdigest() == _CAR_TABLE_SHA256
    assert random_scene(3, family="table") == random_scene(3)


def test_car_floor_family_is_unchanged():
    import hashlib

    from rmpc_jax.scene import HELDOUT_SEEDS

    h = hashlib.sha256()
    for n in (3, 5):
        for seed in range(21):
            h.update(random_scene(seed, num_objects=n, robot="rccar").to_json(indent=None).encode())
    for seed in HELDOUT_SEEDS:
        h.update(random_scene(seed, num_objects=3, robot="rccar").to_json(indent=None).encode())
    assert h.hexdigest() == _CAR_FLOOR_SHA256


@pytest.mark.parametrize("n", [1, 3, 5])
def test_car_floor_family_valid_sized_and_deterministic(n):
    """robot="rccar" draws from the floor family, sized as documented in scene.random."""
    from rmpc_jax.robots import RcCar, RcCarParams
    from rmpc_jax.scene import geometry
    from rmpc_jax.scene.random import (
        FLOOR,
        FLOOR_CLUTTER,
        FLOOR_GAP,
        FLOOR_GOAL,
        FLOOR_START,
    )

    p = RcCarParams()
    room = np.hypot(p.wheelbase / np.tan(p.max_steer) + p.width / 2, p.length / 2 + p.reach)
    assert room == pytest.approx(0.636, abs=1e-3)
    yaws = []
    for seed in range(12):
        s = random_scene(seed, num_objects=n, robot="rccar")
        assert s == random_scene(seed, num_objects=n, robot="rccar")
        assert Scene.from_json(s.to_json()) == s
        s.validate()
        assert s.workspace == FLOOR and (FLOOR.x, FLOOR.y) == ((-1.0, 1.0), (-1.0, 1.0))
        assert s.robot.kind == "rccar" and len(s.objects) == n and s.target == 0
        t = s.objects[0]
        assert FLOOR.x[0] + room <= t.x <= FLOOR.x[1] - room
        assert FLOOR.y[0] + room <= t.y <= FLOOR.y[1] - room
        assert FLOOR_GOAL[0] <= np.hypot(s.goal.x - t.x, s.goal.y - t.y) <= FLOOR_GOAL[1]
        assert FLOOR_START[0] <= np.hypot(s.robot.x - t.x, s.robot.y - t.y) <= FLOOR_START[1]
        polys = [geometry.polygon(o.x, o.y, o.yaw, o.footprint) for o in s.objects]
        for i in range(n):
            for j in range(i + 1, n):
                assert not geometry.overlap(polys[i], polys[j], FLOOR_GAP - 1e-6)
        car = geometry.box_polygon(s.robot.x, s.robot.y, s.robot.yaw, RcCar.half_extents(p))
        assert not any(geometry.overlap(car, q, FLOOR_GAP - 1e-6) for q in polys)
        for o in s.objects[1:]:  # near the target (the one on the line too)
            assert np.hypot(o.x - t.x, o.y - t.y) <= FLOOR_CLUTTER
        yaws.append(s.robot.yaw)
    assert np.ptp(yaws) > 1.0  # the car starts at any heading
    assert random_scene(0, robot="rccar") != random_scene(1, robot="rccar")
    with pytest.raises(ValueError, match="family: 'floor' is for a robot that turns"):
        random_scene(0, family="floor")
    with pytest.raises(ValueError, match="family: unknown 'lawn'"):
        random_scene(0, robot="rccar", family="lawn")
    from rmpc_jax.scene import Workspace

    with pytest.raises(ValueError, match="workspace: a floor for 'rccar' needs more than 1.27 m"):
        random_scene(0, robot="rccar", workspace=Workspace((-0.6, 0.6), (-0.45, 0.45)))


def test_plan_solver_builds_the_planning_model_only():
    """``compile_scene(plan_solver=...)``: the look-ahead's model gets the settings, the world not."""
    from rmpc_jax.scene.compile import PlanSolver

    scene = random_scene(0, num_objects=3)
    ps = PlanSolver.parse("2,4,1e-6,norefsafe")
    assert (ps.iterations, ps.ls_iterations, ps.tolerance, ps.refsafe) == (2, 4, 1e-6, False)
    assert PlanSolver.parse(ps.label()) == ps and PlanSolver.parse("6,10,1e-8").as_built
    c = compile_scene(scene, plan_solver=ps)
    o, w = c.plan_mj_model.opt, c.mj_model.opt
    refsafe = int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    assert (o.iterations, o.ls_iterations, o.tolerance) == (2, 4, 1e-6) and o.disableflags & refsafe
    assert (w.iterations, w.ls_iterations, w.tolerance) == (SOLVER_ITERATIONS, LS_ITERATIONS, 1e-8)
    assert not w.disableflags & refsafe
    assert (c.plan_model.opt.iterations, c.plan_model.opt.ls_iterations) == (2, 4)
    assert float(c.plan_model.opt.tolerance) == pytest.approx(1e-6)
    assert c.plan_model.opt.disableflags & refsafe and not c.mjx_model.opt.disableflags & refsafe
    assert c.plan_mj_model.npair == c.mj_model.npair and c.plan_solver == ps
    both = compile_scene(scene, plan_solver=ps, prune_obstacle_pairs=True)
    assert both.plan_mj_model.npair < c.mj_model.npair and both.plan_mj_model.opt.iterations == 2
    built = compile_scene(scene, plan_solver=PlanSolver())  # as built: no model of its own
    assert built.plan_model is None and built.plan_solver is None
    for text, match in (("1,4", "plan_solver: expected"), ("0,4,1e-8", "plan_solver.iterations"),
                        ("1,four,1e-8", "plan_solver.ls_iterations"),
                        ("1,4,-1", "plan_solver.tolerance"), ("1,4,nan", "plan_solver.tolerance"),
                        ("1,4,1e-8,off", "plan_solver: expected")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            PlanSolver.parse(text)
    with pytest.raises(ValueError, match="plan_solver.refsafe"):
        PlanSolver(refsafe="no")
    with pytest.raises(ValueError, match="plan_solver: expected a PlanSolver"):
        compile_scene(scene, plan_solver="1,4,1e-8")
