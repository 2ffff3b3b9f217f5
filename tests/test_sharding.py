"""Sharding the evaluation over devices gives the same results as one device.

Runs in a subprocess with two virtual CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``, set for that process only).
"""

import json
import os
import subprocess
import sys

SCRIPT = r"""
import json, pathlib, sys, tempfile
import jax
assert len(jax.local_devices()) == 2, jax.local_devices()
from experiments import sim_eval
out = {}
for n in (1, 2):
    d = pathlib.Path(tempfile.mkdtemp())
    sim_eval.main(["--scenes", "2", "--num-objects", "2", "--steps", "5", "--methods", "direct",
                   "--batch", "2", "--devices", str(n), "--out", str(d)])
    rows = [json.loads(x) for x in (d / "episodes.jsonl").read_text().splitlines()]
    for r in rows:
        r.pop("wall_s")
    out[n] = sorted(rows, key=lambda r: (r["scene"], r["method"]))
print("RESULT" + json.dumps(out))
"""


def test_two_devices_match_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                         timeout=900, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert res.returncode == 0, res.stderr[-3000:]
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT")][-1]
    out = json.loads(line[len("RESULT"):])
    one, two = out["1"], out["2"]
    assert len(one) == len(two) == 2
    for a, b in zip(one, two):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], float):
                assert abs(a[k] - b[k]) <= 1e-5, k
            else:
                assert a[k] == b[k], k
