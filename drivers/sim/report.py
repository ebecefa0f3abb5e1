"""Run report of a simulation: ``trajectory.csv`` and a top-view ``trajectory.png``.

The figure follows the papers' trajectory figures (atrv.md "Motion algorithm", Fig. 13-23): walls,
obstacles as rectangles in their own colours, the robot's path, start and goal.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from nav_core.plugin import report_file


def write_report(sim: Any, report_dir: str | Path, goal: tuple[float, float, float] | None,
                 goal_reached: bool, title: str | None = None) -> dict[str, Any]:
    """Write ``trajectory.csv`` (t, x, y, theta, v, omega) and ``trajectory.png`` into ``report_dir``.

    Parameters
    ----------
    sim : a :class:`drivers.sim.core.Simulator` after the run.
    goal : ``(x, y, tolerance_m)`` or None.
    title : a label for the figure's title (the run's variant), or None.

    Returns
    -------
    dict
        ``goal_reached``, ``collisions``, ``path_length_m``, ``min_clearance_m`` (closest approach
        of the footprint to any box, from geometry; 0 after a collision), ``sim_time_s``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    from drivers.sim.core import rect_corners

    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    traj = np.asarray(sim.trajectory, float).reshape(-1, 6)
    result = outcome(sim, goal_reached, goal)
    with report_file(out / "trajectory.csv", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "x", "y", "theta", "v", "omega"])
        for row in traj:
            w.writerow([f"{row[0]:.6f}"] + [f"{v:.6f}" for v in row[1:]])
    path_len = result["path_length_m"]

    world = sim.world
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=100)
    a = world.arena
    if a.walls:
        cx, cy = a.centre
        ax.add_patch(Polygon(rect_corners(cx, cy, 0.0, a.length_m, a.width_m), closed=True, fill=False,
                             edgecolor="0.2", linewidth=3))
    for b in world.boxes:
        x, y, yaw = sim.box_pose[b.name]
        colour = b.rgba[:3] if not b.faces else b.faces.get("+x", b.rgba)[:3]
        ax.add_patch(Polygon(rect_corners(x, y, yaw, b.size[0], b.size[1]), closed=True, facecolor=colour,
                             edgecolor="k", label=None))
        # above the box: a name is often wider than the box it names
        ax.annotate(b.name, (x, y + 0.5 * max(b.size[0], b.size[1]) + 0.08), ha="center", va="bottom", fontsize=7)
    for ball in world.balls:
        ax.add_patch(Circle(ball.position, ball.radius_m, color=ball.rgba[:3]))
        if ball.waypoints:
            p = np.asarray([ball.position, *ball.waypoints])
            ax.plot(p[:, 0], p[:, 1], ":", color=ball.rgba[:3], linewidth=1)
    ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:blue", linewidth=1.8, label="robot path")
    fp = sim.robot.footprint
    ax.add_patch(Polygon(rect_corners(*traj[-1, 1:4], fp.length_m, fp.width_m), closed=True, fill=False,
                         edgecolor="tab:blue", linestyle="--", label="robot at the end"))
    ax.plot(traj[0, 1], traj[0, 2], "o", color="tab:green", markersize=8, label="start")
    if goal is not None:
        ax.add_patch(Circle(goal[:2], goal[2], fill=False, edgecolor="tab:red", label="goal tolerance"))
        ax.plot(goal[0], goal[1], "*", color="tab:red", markersize=14, label="goal")
    hits = np.asarray(getattr(sim, "collision_xy", []), float).reshape(-1, 2)
    if len(hits):
        ax.plot(hits[:, 0], hits[:, 1], "x", color="red", markersize=10, markeredgewidth=2.5, label="collision")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    clear = sim.min_clearance
    head = f"{world.name} / {sim.robot.name}" + (f": {title}" if title else "")
    stats = ((f"goal {'reached' if goal_reached else 'not reached'}, " if goal is not None else "")
             + f"path {path_len:.2f} m, collisions {sim.collisions}"
             + (f", min clearance {clear:.2f} m" if math.isfinite(clear) else ""))
    ax.set_title(f"{head}\n{stats}", fontsize=10)
    # outside the arena, so it never covers the goal, a box or the robot
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    with report_file(out / "trajectory.png", "wb") as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return result


def outcome(sim: Any, goal_reached: bool, goal: tuple[float, ...] | None = None) -> dict[str, Any]:
    """``goal_reached``, ``final_goal_distance_m`` (from the last pose to ``goal``'s x, y; None without
    a goal), ``collisions`` and ``collided_with`` (the objects touched, sorted, each once),
    ``path_length_m`` (to the µm), ``min_clearance_m`` (closest approach of the footprint to any box,
    from geometry; 0 once the robot touched a box or a wall; None with neither), ``sim_time_s`` (to the
    ns, as the stamps) of a simulation."""
    traj = np.asarray(sim.trajectory, float).reshape(-1, 6)
    path_len = float(np.hypot(*np.diff(traj[:, 1:3], axis=0).T).sum()) if len(traj) > 1 else 0.0
    clear = sim.min_clearance
    x, y, _ = sim.pose()
    final = round(math.hypot(x - goal[0], y - goal[1]), 6) if goal is not None else None
    return {"goal_reached": bool(goal_reached), "final_goal_distance_m": final, "collisions": int(sim.collisions),
            "collided_with": sorted(set(sim.collided_with)), "path_length_m": round(path_len, 6),
            "min_clearance_m": float(clear) if math.isfinite(clear) else None, "sim_time_s": round(float(sim.t), 9)}
