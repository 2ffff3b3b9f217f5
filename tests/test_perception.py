"""Perception: sensor vs analytic ray hits, generator, training, shipped accuracy, errors.

Also recomposition into a valid scene and the closed-loop entry point.
"""

import dataclasses
import math
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import optax
import pytest

from rmpc_jax import library
from rmpc_jax.perception import (
    NOISELESS,
    Camera,
    SensorNoise,
    detect,
    fit,
    load_point_cloud,
    match_template,
    model,
    perceive_scene,
    recompose,
    recompose_objects,
    render_point_cloud,
    save_point_cloud,
    segment,
    sensor,
    synth,
    views,
    workspace_camera,
)
from rmpc_jax.perception.score import score_scene, summarise
from rmpc_jax.scene import (
    Goal,
    Object,
    Robot,
    Scene,
    Workspace,
    compile_scene,
    initial_qpos,
    random_scene,
    scene_mjcf,
)
from rmpc_jax.scene.random import FLOOR, TABLE

# Ray casting is float64 in MuJoCo; the cloud is float32 (6e-8 relative at ~1 m).
_RAY_TOL = 1e-6

# Regression guards of the shipped detector on a small fixed held-out set (the first 8
# evaluation scenes, 52 objects). Measured there with the shipped weights: precision,
# recall and category accuracy 1.0 (52 of 52), median position error 0.35 mm, median yaw
# error 0.23 deg. Floors sit just below (one miss allowed), ceilings just above; they
# catch a regression and do not restate the goals (docs/perception.md).
_HELDOUT_SEEDS = range(synth.HELDOUT_SEED_START, synth.HELDOUT_SEED_START + 8)
_FLOORS = {"precision": 0.98, "recall_visible": 0.98, "category_accuracy_visible": 0.98}
_CEILINGS = {"position_error_median_m": 0.0006, "yaw_error_median_deg": 0.4}

BOX_XML = """
<mujoco><worldbody>
  <geom name="floor" type="plane" size="2 2 0.1"/>
  <geom name="box" type="box" pos="0.1 -0.05 0.1" size="0.1 0.08 0.1"/>
</worldbody></mujoco>
"""


@pytest.fixture(scope="module")
def box_world():
    m = mujoco.MjModel.from_xml_string(BOX_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


@pytest.fixture(scope="module")
def heldout():
    return [views.render_view(synth.make_drop_scene(s), 0) for s in _HELDOUT_SEEDS]


# --------------------------------------------------------------------------- sensor


def test_sensor_depth_matches_analytic_ray_hits(box_world):
    m, d = box_world
    # Straight down from 1 m above the box centre: every ray hits the top (z = 0.2) or
    # the floor (z = 0); depth is the drop along the optical axis, 0.8 m or 1.0 m.
    cam = Camera.look_at((0.1, -0.05, 1.0), (0.1, -0.05, 0.0), up=(0, 1, 0), width=64,
                         height=48, hfov_deg=40)
    image = sensor.cast_depth(m, d, cam)
    rays = cam.rays
    t_top = (0.2 - 1.0) / rays[:, 2]
    hit = cam.position + t_top[:, None] * rays
    on_top = (np.abs(hit[:, 0] - 0.1) <= 0.1) & (np.abs(hit[:, 1] + 0.05) <= 0.08)
    expected = np.where(on_top, 0.8, 1.0).reshape(48, 64)
    assert on_top.sum() > 300
    np.testing.assert_allclose(image.depth, expected, atol=1e-9)
    assert np.all((image.geomid.reshape(-1) == m.geom("box").id) == on_top)
    points = render_point_cloud(m, d, cam, None, NOISELESS)
    assert points.dtype == np.float32 and points.shape == (64 * 48, 3)
    np.testing.assert_allclose(points[:, 2], np.where(on_top, 0.2, 0.0), atol=_RAY_TOL)


def test_sensor_oblique_points_lie_on_the_box(box_world):
    m, d = box_world
    cam = Camera.look_at((0.9, -0.7, 0.6), (0.1, -0.05, 0.1), width=80, height=60)
    image = sensor.cast_depth(m, d, cam)
    points, idx = sensor.depth_to_points(image.depth, cam)
    on_box = image.geomid.reshape(-1)[idx] == m.geom("box").id
    q = np.abs(points[on_box] - np.array([0.1, -0.05, 0.1], np.float32))
    sdf = np.max(q - np.array([0.1, 0.08, 0.1], np.float32), axis=1)  # 0 on the surface
    assert on_box.sum() > 100
    np.testing.assert_allclose(sdf, 0.0, atol=_RAY_TOL)
    # From this corner only the top, the +x face and the -y face are in sight.
    p = points[on_box]
    near = lambda a, b: np.abs(a - b) < _RAY_TOL
    assert np.all(near(p[:, 2], 0.2) | near(p[:, 0], 0.2) | near(p[:, 1], -0.13))


def test_sensor_noise_model():
    z = np.full((100, 100), 1.0)
    cos = np.full((100, 100), 0.9)
    cos[:, :10] = 0.05  # grazing: always lost
    image = sensor.DepthImage(z, np.zeros((100, 100), np.int32), cos)
    noise = SensorNoise()
    out = sensor.corrupt_depth(image, noise, np.random.default_rng(0))
    assert np.all(np.isnan(out[:, :10]))
    kept = out[:, 10:]
    assert 0.97 < np.mean(np.isfinite(kept)) < 1.0  # 1 % uniform dropout
    sigma = noise.sigma0 + noise.sigma2 * (1.0 - 0.4) ** 2
    q = np.sqrt(sigma**2 + noise.quantum**2 / 12)  # plus quantisation noise
    assert np.nanstd(kept) == pytest.approx(q, rel=0.1)
    np.testing.assert_allclose(kept[np.isfinite(kept)] / noise.quantum,
                               np.round(kept[np.isfinite(kept)] / noise.quantum), atol=1e-6)
    with pytest.raises(ValueError, match="rng"):
        sensor.corrupt_depth(image, noise, None)


def test_point_cloud_io(tmp_path):
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    for name in ("c.npy", "c.ply"):
        save_point_cloud(tmp_path / name, pts)
        np.testing.assert_allclose(load_point_cloud(tmp_path / name), pts, atol=1e-6)
    (tmp_path / "c.xyz").write_text("0 0 0\n")
    with pytest.raises(ValueError, match="unsupported"):
        load_point_cloud(tmp_path / "c.xyz")
    with pytest.raises(ValueError, match="no such file"):
        load_point_cloud(tmp_path / "missing.npy")
    np.save(tmp_path / "bad.npy", np.zeros((4, 2)))
    with pytest.raises(ValueError, match="shape"):
        load_point_cloud(tmp_path / "bad.npy")


def test_point_cloud_ply_errors(tmp_path):
    def ply(name, header, body=b""):
        path = tmp_path / name
        path.write_bytes(b"ply\nformat ascii 1.0\n" + header.encode() + b"end_header\n" + body)
        return path

    no_y = ply("noy.ply", "element vertex 2\nproperty float x\nproperty float z\n", b"0 1\n2 3\n")
    with pytest.raises(ValueError, match=r"^noy\.ply: PLY vertex element has no property 'y'; "
                                         r"found: x, z$"):
        load_point_cloud(no_y)
    faces = ply("faces.ply", "element face 1\nproperty list uchar int vertex_indices\n",
                b"3 0 1 2\n")
    with pytest.raises(ValueError, match=r"^faces\.ply: PLY file has no 'vertex' element$"):
        load_point_cloud(faces)
    xyz = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    short = ply("short.ply", xyz, b"0 1 2\n3 4\n")
    with pytest.raises(ValueError, match=r"^short\.ply: unreadable PLY file"):
        load_point_cloud(short)
    (tmp_path / "junk.ply").write_text("not a ply file\n")
    with pytest.raises(ValueError, match=r"^junk\.ply: not a PLY file"):
        load_point_cloud(tmp_path / "junk.ply")
    assert load_point_cloud(ply("empty.ply", xyz.replace("3", "0", 1))).shape == (0, 3)


def test_camera_checks():
    with pytest.raises(ValueError, match="camera.position"):
        Camera((0.0, 1.0), np.eye(3))
    with pytest.raises(ValueError, match="camera.rotation"):
        Camera((0.0, 0.0, 1.0), 2 * np.eye(3))
    with pytest.raises(ValueError, match="camera.target"):
        Camera.look_at((0, 0, 1), (0, 0, 1))


# --------------------------------------------------------------------------- generator


def test_generator_is_deterministic_per_seed():
    a = views.render_view(synth.make_drop_scene(11), 0)
    b = views.render_view(synth.make_drop_scene(11), 0)
    c = views.render_view(synth.make_drop_scene(12), 0)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.point_object, b.point_object)
    np.testing.assert_array_equal(a.visibility, b.visibility)
    assert a.objects == b.objects
    assert a.objects != c.objects
    assert 4 <= len(a.objects) <= 8
    assert all(o.rest in synth.REST_LABELS for o in a.objects)
    assert np.all((a.visibility >= 0) & (a.visibility <= 1))
    first = next(views.drop_stream(11))
    np.testing.assert_array_equal(first.points, a.points)


def test_classify_rest():
    rz = lambda t: np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    side = synth.rest_rotation("side")
    for cat in ("cracker_box", "tomato_soup_can", "mustard_bottle"):
        c = library.LIBRARY[cat]
        for rest, rot in (("upright", np.eye(3)), ("side", side)):
            h = library.footprint(c.shape, c.dims, rest).height / 2
            got, yaw = synth.classify_rest(cat, rz(0.4) @ rot, h)
            assert got == rest and yaw == pytest.approx(0.4)
    flip = np.diag([1.0, -1.0, -1.0])
    assert synth.classify_rest("mustard_bottle", flip, 0.095)[0] == "other"  # on its cap
    assert synth.classify_rest("cracker_box", flip, 0.105)[0] == "upright"
    on_end = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # x axis vertical
    assert synth.classify_rest("cracker_box", on_end, 0.079)[0] == "other"
    assert synth.classify_rest("wood_block", on_end, 0.0425)[0] == "side"  # square: same
    assert synth.classify_rest("sugar_box", np.eye(3), 0.2)[0] == "other"  # stacked


# --------------------------------------------------------------------------- model


def test_tiny_training_lowers_the_loss():
    examples = model.collect_examples(range(2), dataclasses.replace(synth.DropConfig(), views=1))
    assert len(examples) >= 6
    rng = np.random.default_rng(0)
    batch = model.sample_batch(examples, np.arange(len(examples)), rng)
    params = model.init_params(jax.random.PRNGKey(0))
    optimizer = optax.adam(3e-3)
    opt_state = optimizer.init(params)
    step = jax.jit(model.make_train_step(optimizer))
    loss0 = float(model.loss_fn(params, batch))
    for _ in range(30):
        params, opt_state, loss = step(params, opt_state, batch)
    assert np.isfinite(loss0)
    assert float(model.loss_fn(params, batch)) < 0.5 * loss0


def test_model_save_load_round_trip(tmp_path):
    params = model.init_params(jax.random.PRNGKey(1))
    meta = {"categories": list(synth.CATEGORIES), "note": "x"}
    model.save(tmp_path / "w.npz", params, meta)
    loaded, meta2 = model.load(tmp_path / "w.npz")
    assert meta2 == meta
    for k in params:
        np.testing.assert_array_equal(np.asarray(loaded[k]), np.asarray(params[k]))
    with pytest.raises(FileNotFoundError, match="train_detector"):
        model.load(tmp_path / "none.npz")


def test_fit_recovers_a_box_pose():
    # Noiseless points on the top and the two faces of a cracker box seen from +x, +y.
    t = fit.shape_table()
    k = synth.CATEGORIES.index("cracker_box")
    c = library.LIBRARY["cracker_box"]
    hx, hy, hz = np.array(c.dims) / 2
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (3, 60, 2))
    local = np.concatenate([
        np.c_[u[0, :, 0] * hx, u[0, :, 1] * hy, np.full(60, hz)],
        np.c_[np.full(60, hx), u[1, :, 0] * hy, u[1, :, 1] * hz],
        np.c_[u[2, :, 0] * hx, np.full(60, hy), u[2, :, 1] * hz],
    ])[:128]
    pose = np.array([0.2, -0.1, 0.5])
    cz, sz = math.cos(pose[2]), math.sin(pose[2])
    world = local @ np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]).T + [pose[0], pose[1], hz]
    got, cost = jax.jit(fit.fit_segment)(
        jnp.asarray(world, jnp.float32), t.planes[k, 0], t.centre_height[k, 0],
        jnp.asarray(pose[:2] + [0.02, -0.015], jnp.float32), jnp.float32(pose[2] + 0.25 + np.pi / 2),
    )
    got = np.asarray(got)
    assert np.hypot(*(got[:2] - pose[:2])) < 1e-3
    assert detect.yaw_error("cracker_box", "upright", float(got[2]), pose[2]) < np.deg2rad(0.5)
    assert float(cost) < 1e-8


def test_yaw_error_symmetry():
    assert detect.yaw_error("cracker_box", "upright", 0.1 + np.pi, 0.1) == pytest.approx(0.0, abs=1e-9)
    assert detect.yaw_error("wood_block", "upright", 0.1 + np.pi / 2, 0.1) == pytest.approx(0.0, abs=1e-9)
    assert detect.yaw_error("tomato_soup_can", "upright", 2.0, 0.1) == 0.0
    assert detect.yaw_error("mustard_bottle", "side", 0.1 + np.pi, 0.1) == pytest.approx(np.pi)
    assert detect.yaw_error("cracker_box", "side", 0.3, -0.3) == pytest.approx(0.6)


# --------------------------------------------------------------------------- detector


def test_shipped_detector_meets_its_floor(heldout):
    scored = [score_scene(s, recompose_objects(s.points), 0.25) for s in heldout]
    m = summarise(scored)
    for key, floor in _FLOORS.items():
        assert m[key] >= floor, (key, m[key])
    for key, ceiling in _CEILINGS.items():
        assert m[key] <= ceiling, (key, m[key])


def test_recompose_returns_a_valid_scene(heldout):
    s = heldout[0]
    dets = recompose_objects(s.points)
    scene = recompose(s.points)
    scene.validate()
    assert len(scene.objects) == len(dets)
    by_name = recompose(s.points, target=dets[-1].category)
    assert by_name.objects[by_name.target].category == dets[-1].category
    robot = Robot("pusher", -0.9, -0.9, 0.0)
    goal = Goal(0.5, 0.5, 0.05)
    given = recompose(s.points, robot=robot, goal=goal, target=(dets[1].x, dets[1].y))
    assert given.robot == robot and given.goal == goal and given.target == 1
    # A camera-frame cloud with its camera gives the same objects.
    local = s.camera.world_to_camera(s.points)
    again = recompose_objects(local, s.camera)
    assert [d.category for d in again] == [d.category for d in dets]
    np.testing.assert_allclose([[d.x, d.y] for d in again], [[d.x, d.y] for d in dets], atol=2e-3)


def test_same_batch_size_does_not_recompile(heldout):
    det = detect.load_detector()
    sizes = [len(segment.segment_cloud(s.points)) for s in heldout]
    same = [s for s, n in zip(heldout, sizes) if 4 < n <= 8][:2]
    assert len(same) == 2
    detect.detect_segments(segment.segment_cloud(same[0].points), det)
    n = detect._infer._cache_size()
    detect.detect_segments(segment.segment_cloud(same[1].points), det)
    assert detect._infer._cache_size() == n


# --------------------------------------------------------------------------- robustness


def _table_cloud(n: int = 4000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.5, 0.5, (n, 2))
    return np.c_[xy, rng.normal(0, 0.001, n)].astype(np.float32)


def test_empty_cloud_is_a_value_error():
    with pytest.raises(ValueError, match="empty"):
        recompose_objects(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="empty"):
        recompose(np.zeros((0, 3)))


def test_malformed_cloud_is_a_value_error():
    with pytest.raises(ValueError, match="shape"):
        recompose_objects(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="array of numbers"):
        recompose_objects([["a", "b", "c"]])


def test_all_points_on_the_plane_warns_and_finds_nothing():
    with pytest.warns(UserWarning, match="no objects above the table"):
        assert recompose_objects(_table_cloud()) == []
    with pytest.warns(UserWarning), pytest.raises(ValueError, match="no objects detected"):
        recompose(_table_cloud())


def test_no_plane_is_a_value_error():
    rng = np.random.default_rng(0)
    wall = np.c_[np.zeros(3000), rng.uniform(-0.5, 0.5, (3000, 2))]  # a vertical plane only
    with pytest.raises(ValueError, match="no table plane"):
        recompose_objects(wall)


FAR_BOX_XML = """
<mujoco><worldbody>
  <geom name="floor" type="plane" size="1 1 0.1"/>
  <geom name="box" type="box" pos="0.8 0.8 0.03" size="0.05 0.04 0.03"/>
</worldbody></mujoco>
"""


def test_band_floor_is_the_height_noise_of_a_depth_error():
    """The band against a finite difference: a floor point's depth moved by ``dz``."""
    cam = workspace_camera(FLOOR.x, FLOOR.y)
    plane = segment.Plane(np.array([0.0, 0.0, 1.0]), 0.0, 0)
    floor = np.array([[0.0, 0.0, 0.0], [0.9, 0.9, 0.0], [-0.9, -0.9, 0.0]], np.float32)
    depth = cam.world_to_camera(floor)[:, 2]
    dz = 1e-4
    moved = cam.camera_to_world(cam.world_to_camera(floor) * (1 + dz / depth)[:, None])
    rise_per_depth = moved[:, 2] / dz  # height change per metre of depth error
    config = segment.SegmentConfig(band_sigmas=2.5, min_height=1e-4)
    want = 2.5 * SensorNoise().depth_sigma(depth) * np.abs(rise_per_depth)
    got = segment.band_floor(floor, floor[:, 2], plane, cam, config)
    np.testing.assert_allclose(got, want, rtol=1e-4)  # float32 points
    assert got[1] > got[0] > got[2]  # widest at the far corner, narrowest at the near one
    assert segment.band_floor(floor, floor[:, 2], plane, None, config) == config.min_height
    wide = segment.band_floor(floor, floor[:, 2], plane, cam, segment.SegmentConfig())
    assert np.all(wide >= segment.SegmentConfig().min_height)


def test_range_grown_band_drops_the_noisy_floor_and_keeps_a_far_box():
    """The car's floor camera, a 6 cm box in the far corner (~3.1 m away), the default sensor.

    With the fixed 8 mm band most segments are floor noise; with the camera's range-grown
    band none is, and the box is still one segment at its place.
    """
    m = mujoco.MjModel.from_xml_string(FAR_BOX_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = workspace_camera(FLOOR.x, FLOOR.y)
    box = np.array([0.8, 0.8])
    for seed in range(3):
        pts = render_point_cloud(m, d, cam, np.random.default_rng(seed))
        fixed = segment.segment_cloud(pts)
        grown = segment.segment_cloud(pts, camera=cam)
        noise_fixed = np.linalg.norm(fixed.centre - box, axis=1) > 0.15
        assert noise_fixed.mean() > 0.5, (seed, len(fixed))
        assert len(grown) == 1, (seed, grown.centre)
        assert np.linalg.norm(grown.centre[0] - box) < 0.02  # the seen points' box, not a fit
        # The top: the highest of M sampled points, ~3 sigma of the ~7 mm height noise there.
        assert grown.extent[0, 2] == pytest.approx(0.06 + 0.02, abs=0.01)


def test_band_config_is_checked():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="config.band_sigmas"):
            segment.SegmentConfig(band_sigmas=bad)
    assert segment.SegmentConfig(band_sigmas=0.0).band_sigmas == 0.0  # the fixed band


def test_nan_points_are_dropped_with_a_warning(heldout):
    s = heldout[1]
    clean = recompose_objects(s.points)
    dirty = np.concatenate([s.points, np.full((3, 3), np.nan, np.float32)])
    dirty[-2, 0] = 1.0  # a partly finite row is still dropped
    with pytest.warns(UserWarning, match="dropped 3 non-finite points"):
        got = recompose_objects(dirty)
    assert got == clean
    with pytest.raises(ValueError, match=rf"points\[{len(s.points)}\]: non-finite"):
        recompose_objects(dirty, nan_policy="raise")
    with pytest.raises(ValueError, match="no finite points"), pytest.warns(UserWarning):
        recompose_objects(np.full((5, 3), np.nan))


def test_millimetres_are_a_value_error(heldout):
    with pytest.raises(ValueError, match="millimetres"):
        recompose_objects(heldout[0].points * 1000.0)


# --------------------------------------------------------------------------- closed loop


def test_match_template_updates_detected_and_keeps_the_rest():
    template = Scene(
        Workspace(),
        Robot("pusher", -0.8, 0.0, 0.0),
        (Object("cracker_box", 0.0, 0.0, 0.2), Object("tomato_soup_can", 0.3, 0.0, 0.0),
         Object("sugar_box", -0.3, 0.3, -0.4)),
        0,
        Goal(0.5, 0.5),
    )
    dets = [
        detect.Detection("tomato_soup_can", "upright", 0.31, 0.005, 1.0, 0.9, 0.001, 300),
        detect.Detection("cracker_box", "upright", 0.01, -0.01, 0.25 - np.pi, 0.9, 0.001, 900),
        detect.Detection("foam_brick", "upright", 0.8, 0.8, 0.0, 0.9, 0.001, 100),  # unknown
    ]
    scene, matched = match_template(template, dets)
    assert matched.tolist() == [True, True, False]
    assert [o.category for o in scene.objects] == [o.category for o in template.objects]
    assert scene.template_key() == template.template_key()
    box, can, sugar = scene.objects
    assert (box.x, box.y) == (0.01, -0.01) and box.yaw == pytest.approx(0.25)  # turned by pi
    assert (can.x, can.y, can.yaw) == (0.31, 0.005, 0.0)  # an upright can keeps its yaw
    assert sugar == template.objects[2]


def test_perceive_scene_tracks_a_free_world():
    truth = random_scene(3, num_objects=5)
    m = mujoco.MjModel.from_xml_string(scene_mjcf(truth, "free"))
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(truth, "free")
    mujoco.mj_forward(m, d)
    cam = Camera.look_at((0.0, -0.9, 1.2), (0.0, 0.0, 0.0))
    # The planner's previous belief: every object 2 cm off.
    stale = dataclasses.replace(
        truth, objects=tuple(dataclasses.replace(o, x=o.x + 0.02) for o in truth.objects)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = perceive_scene(m, d, cam, np.random.default_rng(0), stale)
    assert got.template_key() == truth.template_key()
    err = [np.hypot(a.x - b.x, a.y - b.y) for a, b in zip(got.objects, truth.objects)]
    assert max(err) < 0.01, err
    # A camera that sees no table: the previous belief is kept, with a warning.
    away = Camera.look_at((0.0, 0.0, 1.0), (0.0, 0.0, 3.0))
    with pytest.warns(UserWarning, match="keeping the previous poses"):
        assert perceive_scene(m, d, away, np.random.default_rng(0), stale) == stale


def test_forced_classes_are_fitted(heldout):
    det = detect.load_detector()
    segs = segment.segment_cloud(heldout[2].points)
    free = detect.detect_segments(segs, det)
    force = np.full((len(segs), 2), -1)
    k = synth.CATEGORIES.index("wood_block")
    force[0] = (k, 1)
    forced = detect.detect_segments(segs, det, force)
    assert (forced[0].category, forced[0].rest) == ("wood_block", "side")
    assert forced[1:] == free[1:]


def test_perceive_scene_sees_the_planar_model_with_visual_geoms():
    truth = random_scene(5, num_objects=6)
    compiled = compile_scene(truth, visual=True)  # collision prisms in group 3 stay hidden
    cam = Camera.look_at((0.0, -0.9, 1.2), (0.0, 0.0, 0.0))
    stale = dataclasses.replace(
        truth, objects=tuple(dataclasses.replace(o, y=o.y - 0.03) for o in truth.objects)
    )
    got = perceive_scene(compiled.mj_model, compiled.new_data(), cam, np.random.default_rng(0),
                         stale)
    err = [np.hypot(a.x - b.x, a.y - b.y) for a, b in zip(got.objects, truth.objects)]
    assert max(err) < 0.01, err


def _floor_points(ws, n=101):
    """An n x n grid of points on the floor of workspace ``ws`` (n^2, 3)."""
    g = np.stack(np.meshgrid(np.linspace(*ws.x, n), np.linspace(*ws.y, n)), -1).reshape(-1, 2)
    return np.c_[g, np.zeros(len(g))]


def test_camera_sees_what_its_pixel_rays_reach():
    """``Camera.sees`` against the camera's own pixel rays.

    A point on the ray through a pixel is seen, one just beyond the image's edge is not.
    """
    cam = Camera.look_at((0.2, -0.9, 1.2), (0.1, 0.0, 0.0), width=64, height=48)
    u = np.array([0.5, 63.5, 32.0, -0.5, 64.5, 10.0])
    v = np.array([0.5, 47.5, 24.0, 10.0, 10.0, 48.5])
    pts = cam.position + 1.3 * cam.pixel_rays(u, v)
    assert cam.sees(pts).tolist() == [True, True, True, False, False, False]
    assert not cam.sees(cam.position[None] - cam.rotation[:, 2][None])[0]  # behind it
    assert not cam.sees(pts[:1], margin=0.5)[0]  # a corner pixel lies outside the central half


def test_workspace_camera_keeps_the_tables_view_and_sees_the_whole_floor():
    old = Camera.look_at((0.0, -0.9, 1.2), (0.0, 0.0, 0.0))  # the camera of every study so far
    table = workspace_camera(TABLE.x, TABLE.y)
    np.testing.assert_array_equal(table.position, old.position)
    np.testing.assert_array_equal(table.rotation, old.rotation)
    assert (table.width, table.height, table.fx, table.cx) == (old.width, old.height, old.fx, old.cx)
    assert old.sees(_floor_points(TABLE)).all()
    # The table's camera sees 77 % of the car's floor; the floor's camera all of it, from
    # further back along the same line of sight, with more pixels.
    assert old.sees(_floor_points(FLOOR)).mean() == pytest.approx(0.768, abs=0.01)
    floor = workspace_camera(FLOOR.x, FLOOR.y)
    assert floor.sees(_floor_points(FLOOR), margin=sensor.VIEW_MARGIN - 1e-6).all()
    back = floor.position[1:] / np.asarray(sensor.TABLE_VIEW)[1:]  # the factor along y and z
    assert floor.position[0] == 0.0 and back[0] == pytest.approx(back[1], rel=1e-12)
    assert 1.0 < back[0] < 2.0 and floor.width == math.ceil(320 * back[0])
    # The least such factor: 1 % nearer, a corner leaves the image.
    nearer = Camera.look_at(0.99 * floor.position, (0.0, 0.0, 0.0), width=floor.width,
                            height=floor.height)  # fmt: skip
    assert not nearer.sees(_floor_points(FLOOR, 3), margin=sensor.VIEW_MARGIN).all()
    with pytest.raises(ValueError, match="workspace: expected finite ranges"):
        workspace_camera((0.5, -0.5), (0.0, 1.0))


def test_the_floor_camera_perceives_an_object_in_a_corner_of_the_floor():
    """A box in the floor's near corner, 0.8 m in front of its centre.

    The table's camera does not see it (the belief keeps its stale pose); the floor's finds it.
    """
    truth = Scene.from_dict({
        "version": 1,
        "workspace": {"x": list(FLOOR.x), "y": list(FLOOR.y)},
        "robot": {"kind": "rccar", "x": -0.6, "y": 0.6, "yaw": 0.0},
        "objects": [{"category": "cracker_box", "x": 0.0, "y": 0.1, "yaw": 0.3},
                    {"category": "sugar_box", "x": 0.7, "y": -0.8, "yaw": -0.4}],
        "target": 0,
        "goal": {"x": 0.4, "y": 0.1, "tolerance": 0.05},
    })  # fmt: skip
    m = mujoco.MjModel.from_xml_string(scene_mjcf(truth, "free"))
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(truth, "free")
    mujoco.mj_forward(m, d)
    stale = dataclasses.replace(
        truth, objects=tuple(dataclasses.replace(o, x=o.x - 0.03) for o in truth.objects)
    )
    old = Camera.look_at((0.0, -0.9, 1.2), (0.0, 0.0, 0.0))
    for cam, corner_seen in ((old, False), (workspace_camera(FLOOR.x, FLOOR.y), True)):
        got = perceive_scene(m, d, cam, np.random.default_rng(0), stale)
        err = [np.hypot(a.x - b.x, a.y - b.y) for a, b in zip(got.objects, truth.objects)]
        assert err[0] < 0.01, err  # the target, in view of both
        assert (err[1] < 0.01) == corner_seen, err
