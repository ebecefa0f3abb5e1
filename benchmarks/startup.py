"""Cold and warm start: time from a fresh process to the first range out of the ATRV vision chain.

    python benchmarks/startup.py [--pipeline pipelines/atrv_rotated.yaml] [--runs 5]

Each row is fresh ``navflow run PIPELINE --frames 3 --report DIR`` processes (``python -m
nav_core.cli``, exactly the user's command): (1) cold — one process on an empty numba cache, every
kernel compiles; (2) warm — ``--runs`` more on that cache, kernels load from it; (3) ``navflow
warmup`` into a second empty cache, then ``--runs`` processes on it. Each process builds the graph,
opens the simulator (MuJoCo + EGL), renders the first stereo pair and runs it through threshold ->
Gauss -> Moravec -> correspondence -> range. "first range" is the range node's ``first_output_s``
from the run's summary.json: seconds from the process importing navflow's runtime (its first line)
to that node's first output; the median and the spread of the runs are printed, with the median
wall time of the whole process (which also writes the report and its trajectory plot). Python writes
its byte code as by default (PYTHONDONTWRITEBYTECODE is dropped). Before the GC policy
(nav_core/gcpolicy.py) the children were a script tapping every output, which also made the
simulator render its ground-truth images (nobody reads them in ``navflow run``): compare numbers
across that change with care.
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

def child(pipeline: str, cache: str, node: str) -> dict:
    """One fresh ``navflow run PIPELINE --frames 3 --report DIR`` process, exactly as a user starts
    it; the first range is the range node's ``first_output_s`` in DIR/summary.json (seconds from
    the process importing navflow's runtime, its first line, to that node's first output)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # a warm start is warm in both caches: numba's and Python's byte code. Some hosts set
    # PYTHONDONTWRITEBYTECODE, which leaves every start compiling navflow's sources (~0.1-0.2 s)
    # unless `navflow warmup` wrote them; the children run as a default Python install does.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    with tempfile.TemporaryDirectory() as rdir:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", pipeline, "--frames", "3",
                              "--report", rdir], cwd=REPO, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if out.returncode != 0:
            raise SystemExit(f"child failed: {out.stderr.strip().splitlines()[-1:]}")
        summary = json.loads((Path(rdir) / "summary.json").read_text())
    first = summary["nodes"][node]["first_output_s"]
    if first is None:
        raise SystemExit(f"node {node!r} emitted nothing in 3 ticks: {summary['exit_reason']}")
    return {"first_range_s": first, "process_s": wall}


def _median(v: list[float]) -> float:
    v = sorted(v)
    return v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2


def _row(label: str, runs: list[dict]) -> str:
    f = sorted(r["first_range_s"] for r in runs)
    p = sorted(r["process_s"] for r in runs)
    med = _median
    spread = f"{f[0]:.2f}-{f[-1]:.2f}" if len(f) > 1 else ""
    return f"{label:38s} {med(f):16.2f} {spread:>11s} {med(p):12.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pipeline", default="pipelines/atrv_rotated.yaml")
    ap.add_argument("--node", default="range", help="the node whose first output ends the start")
    ap.add_argument("--runs", type=int, default=5, help="warm processes per row (median printed)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as c1, tempfile.TemporaryDirectory() as c2:
        cold = child(args.pipeline, c1, args.node)
        warm = [child(args.pipeline, c1, args.node) for _ in range(args.runs)]
        env = dict(os.environ, NUMBA_CACHE_DIR=c2)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup"], cwd=REPO, env=env, check=True,
                       capture_output=True)
        warmup_s = time.perf_counter() - t0
        after = [child(args.pipeline, c2, args.node) for _ in range(args.runs)]
    print(f"{'run':38s} {'first range (s)':>16s} {'range':>11s} {'process (s)':>12s}")
    print(_row("cold (empty numba cache)", [cold]))
    print(_row(f"warm (same cache, {args.runs} runs)", warm))
    print(_row(f"after navflow warmup ({warmup_s:.1f} s, {args.runs} runs)", after))
    wm = _median([r["first_range_s"] for r in warm])
    print(f"warm / cold first-frame ratio: {wm / cold['first_range_s']:.3f} (target: warm <= 1 s)")


if __name__ == "__main__":
    main()
