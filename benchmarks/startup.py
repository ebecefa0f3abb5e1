"""Cold and warm start: time from a fresh process to the first range out of the ATRV vision chain.

    python benchmarks/startup.py [--pipeline pipelines/atrv_rotated.yaml]

Runs three fresh processes on one empty numba cache directory: (1) cold — every kernel compiles;
(2) warm — the same command again, kernels load from the cache; (3) after ``navflow warmup`` into a
second empty cache, a first run. Each process builds the graph, opens the simulator (MuJoCo + EGL),
renders the first stereo pair and runs it through threshold -> Gauss -> Moravec -> correspondence
-> range (Python writes its byte code as by default: PYTHONDONTWRITEBYTECODE is dropped); the time printed is from interpreter start (``python -X importtime`` not needed: the
child measures from its first line) to that first RangeEstimate, and the whole process's wall time.
Target (issue 4): a fresh process with a warm cache reaches its first frame within 1 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import time, json, sys
t0 = time.perf_counter()
from nav_core.graph import load_graph
from nav_core.executors.lockstep import LockstepExecutor
first = {}
def cb(node, port, msg):
    if port == "range" and "t" not in first:
        first["t"] = time.perf_counter() - t0
ex = LockstepExecutor(load_graph(sys.argv[1]), on_output=cb)
res = ex.run(frames=3)
print(json.dumps({"first_range_s": first.get("t"), "reason": res.reason}))
"""


def child(pipeline: str, cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # a warm start is warm in both caches: numba's and Python's byte code. Some hosts set
    # PYTHONDONTWRITEBYTECODE, which leaves every start compiling navflow's sources (~0.1-0.2 s)
    # unless `navflow warmup` wrote them; the children run as a default Python install does.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, pipeline], cwd=REPO, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"child failed: {out.stderr.strip().splitlines()[-1:]}")
    data = json.loads(out.stdout.strip().splitlines()[-1])
    data["process_s"] = wall
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pipeline", default="pipelines/atrv_rotated.yaml")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as c1, tempfile.TemporaryDirectory() as c2:
        cold = child(args.pipeline, c1)
        warm = child(args.pipeline, c1)
        env = dict(os.environ, NUMBA_CACHE_DIR=c2)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup"], cwd=REPO, env=env, check=True,
                       capture_output=True)
        warmup_s = time.perf_counter() - t0
        after = child(args.pipeline, c2)
    print(f"{'run':38s} {'first range (s)':>16s} {'process (s)':>12s}")
    print(f"{'cold (empty numba cache)':38s} {cold['first_range_s']:16.2f} {cold['process_s']:12.2f}")
    print(f"{'warm (second run, same cache)':38s} {warm['first_range_s']:16.2f} {warm['process_s']:12.2f}")
    print(f"{'after navflow warmup (%.1f s)' % warmup_s:38s} {after['first_range_s']:16.2f} {after['process_s']:12.2f}")
    print(f"warm / cold first-frame ratio: {warm['first_range_s'] / cold['first_range_s']:.3f} (target: warm <= 1 s)")


if __name__ == "__main__":
    main()
