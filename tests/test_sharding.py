"""Sharding over devices gives the same results as one device.

The evaluation is sharded over scenes, the bench's look-ahead over samples.

Runs in a subprocess with two virtual CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``, set for that process only).
"""

import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = r"""
import json, pathlib, sys, tempfile
import jax
assert len(jax.local_devices()) == 2, jax.local_devices()
from rmpc_jax.study.config import EvalConfig
from rmpc_jax.study.evaluate import run_study
out = {}
# One object (the target): the sharded program compiles in half the time of two objects'
# (33 against 62 s under load); the rows compared are the scenes' whole episodes.
for n in (1, 2):
    d = pathlib.Path(tempfile.mkdtemp())
    run_study(EvalConfig.from_flags(scenes=2, num_objects=1, steps=5, methods=("direct",), batch=2,
                         devices=n, out=d), progress=False)
    rows = [json.loads(x) for x in (d / "episodes.jsonl").read_text().splitlines()]
    for r in rows:
        r.pop("wall_s")
    out[n] = sorted(rows, key=lambda r: (r["scene"], r["method"]))
print("RESULT" + json.dumps(out))
"""


BENCH_SCRIPT = r"""
import json
import jax, numpy as np
assert len(jax.local_devices()) == 2, jax.local_devices()
from rmpc_jax.bench import throughput
from rmpc_jax import rmp
from rmpc_jax.scene import Scene, compile_scene
# The pusher behind the box, so that the four weight vectors push it unlike each other.
c = compile_scene(Scene.from_dict({
    "version": 1, "workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
    "robot": {"kind": "pusher", "x": -0.12, "y": 0.0, "yaw": 0.0},
    "objects": [{"category": "cracker_box", "x": 0.0, "y": 0.0, "yaw": 0.0}],
    "target": 0, "goal": {"x": 0.5, "y": 0.0, "tolerance": 0.05}}))
w = rmp.sample_weights(jax.random.PRNGKey(3), 4, include_default=True)  # (K = 4, W)
one = throughput.lookahead_fn(c, 4, 6, 2)[0](w)
two = throughput.lookahead_fn(c, 4, 6, 2, devices=jax.local_devices())[0](w)
ws = throughput.shard_samples(w, jax.local_devices())
try:
    throughput.shard_samples(w[:3], jax.local_devices())
    odd = "accepted"
except ValueError as e:
    odd = str(e)
print("RESULT" + json.dumps({
    "one": np.asarray(one).tolist(), "two": np.asarray(two).tolist(),
    "weights_on": len(ws.sharding.device_set), "returns_on": len(two.sharding.device_set),
    "odd": odd}))
"""


def _run_two_devices(script):
    """Run ``script`` with two virtual CPU devices; the JSON it prints after ``RESULT``."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                         timeout=900, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert res.returncode == 0, res.stderr[-3000:]
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT")][-1]
    return json.loads(line[len("RESULT"):])


def test_bench_lookahead_sharded_over_samples_matches_one_device():
    out = _run_two_devices(BENCH_SCRIPT)
    assert out["weights_on"] == 2 and out["returns_on"] == 2  # K really split over both
    assert np.all(np.isfinite(out["one"])) and len(np.unique(out["one"])) == 4  # samples differ
    np.testing.assert_allclose(out["two"], out["one"], rtol=1e-5, atol=1e-6)
    assert "--samples: K = 3 is not a multiple of the 2 devices" in out["odd"]


def test_two_devices_match_one():
    out = _run_two_devices(SCRIPT)
    one, two = out["1"], out["2"]
    assert len(one) == len(two) == 2
    assert one[0]["robot_path"] != one[1]["robot_path"]  # two scenes, not one twice
    for a, b in zip(one, two):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], float):
                assert abs(a[k] - b[k]) <= 1e-5, k
            else:
                assert a[k] == b[k], k
