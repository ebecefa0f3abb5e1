"""Simulator throughput: sim step + stereo render rate (pairs/s) and its scaling with resolution.

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/sim.py [--frames N]``. Prints pairs/s per
resolution and, as the in-process reference, the ratio to 320x240 (the ATRV/Robotank camera size;
target >= 150 pairs/s on the 2-core VM). Also prints the cost of the ground-truth renders and of the
distortion remap relative to a plain pair.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivers.sim.core import Simulator  # noqa: E402
from drivers.sim.world import load_world  # noqa: E402
from schemas.robot import load_robot_profile  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIZES = [(160, 120), (320, 240), (640, 480), (1280, 960)]


def rate(sim: Simulator, frames: int, width: int, height: int, extra=None) -> float:
    for k in range(5):
        sim.step(0.3, 0.2 * math.sin(k / 7), 0.05)
        sim.render_stereo(width, height)
    t0 = time.perf_counter()
    for k in range(frames):
        sim.step(0.3, 0.2 * math.sin(k / 7), 0.05)
        sim.render_stereo(width, height)
        if extra is not None:
            extra(sim)
    return frames / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    robot = load_robot_profile(ROOT / "pipelines/robots/atrv_mini.yaml")
    world = load_world(ROOT / "pipelines/worlds/atrv_two_obstacles.yaml", seed=0)
    res = {}
    for w, h in SIZES:
        prof = robot.model_copy(update={"camera": robot.camera.model_copy(update={"width": w, "height": h})})
        with Simulator(prof, world, seed=0) as sim:
            n = max(20, args.frames * 320 * 240 // (w * h))
            res[(w, h)] = rate(sim, n, w, h)
    ref = res[(320, 240)]
    print("sim step + stereo pair render (atrv_mini, atrv_two_obstacles)")
    print(f"{'size':>10} {'pairs/s':>9} {'ms/pair':>8} {'rate / 320x240':>15}")
    for (w, h), r in res.items():
        print(f"{w:>5}x{h:<4} {r:9.1f} {1000 / r:8.2f} {r / ref:15.2f}")
    with Simulator(robot, world, seed=0) as sim:
        gt = rate(sim, args.frames // 2, 320, 240, lambda s: (s.gt_mask(), s.depth()))
        son = rate(sim, args.frames // 2, 320, 240, lambda s: s.sonar())
    tank = load_robot_profile(ROOT / "pipelines/robots/robotank.yaml")
    with Simulator(tank, ROOT / "pipelines/worlds/robotank_room.yaml", seed=0, distortion=True) as sim:
        dist = rate(sim, args.frames, 320, 240)
    with Simulator(tank, ROOT / "pipelines/worlds/robotank_room.yaml", seed=0, distortion=False) as sim:
        nodist = rate(sim, args.frames, 320, 240)
    print(f"320x240 pair + gt_mask + depth: {gt:7.1f} /s  (ratio to pair alone {gt / ref:.2f})")
    print(f"320x240 pair + 24-sonar scan:   {son:7.1f} /s  (ratio {son / ref:.2f})")
    print(f"robotank 320x240, distortion remap on/off: {dist:.1f} / {nodist:.1f} pairs/s (ratio {dist / nodist:.2f})")
    print(f"target >= 150 pairs/s at 320x240: {'met' if ref >= 150 else 'NOT met'} ({ref:.0f})")


if __name__ == "__main__":
    main()
