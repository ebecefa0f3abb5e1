"""Table-style 1-D fuzzy estimators (PatrolBot Tables 1-2) and fitting new tables from samples.

PatrolBot estimates the target's depth from its image row ``C_y`` (Table 1) and the rotation angle
from its column ``C_x`` (Table 2) with nine-zone Mamdani systems (spec ``patrolbot.md`` §Fuzzy
estimators). The paper gives only the table coordinates; **interpretation** (the spec's reading):

- input term i is a triangle peaking at table input ``x_i`` with feet at the neighbouring table
  inputs (sorted), and the two end terms are shoulders (membership 1 beyond the end points; the
  input universe is ``[min x, max x]`` and inputs are clipped to it), so at most two rules fire;
- rule i maps zone i to output term i, a triangle peaking at the table output ``y_i`` with feet at
  the neighbouring output values (next lower and next higher distinct table outputs); the end
  output triangles are mirrored (``2 y_0 - y_1``), which widens the output universe by one step on
  each side, so that with evenly spaced outputs (Tables 1-2) the centroid at a table point is
  exactly the table value;
- min implication, max aggregation, centroid over a fine output grid (:mod:`plugins.fuzzy.mamdani`).

Examples
--------
>>> est = table_system(TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM).compile()
>>> round(est(x=205.0)["y"])
2000
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from plugins.fuzzy.mamdani import FuzzySystem, Rule, Term, Variable

__all__ = [
    "ZONES",
    "TABLE1_DEPTH_CY_PX",
    "TABLE1_DEPTH_MM",
    "TABLE2_ANGLE_CX_PX",
    "TABLE2_ANGLE_DEG",
    "table_system",
    "fit_table",
]

#: The paper's zone names, Tables 1-2 (column order).
ZONES = ("VVVB", "VVB", "VB", "B", "M", "S", "VS", "VVS", "VVVS")
#: Table 1: target centroid row C_y (px, 640x480 image) -> distance (mm).
TABLE1_DEPTH_CY_PX = (330.0, 250.0, 205.0, 185.0, 160.0, 148.0, 135.0, 128.0, 120.0)
TABLE1_DEPTH_MM = (1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0, 4500.0, 5000.0)
#: Table 2: target centroid column C_x (px) -> rotation angle (deg, left positive).
TABLE2_ANGLE_CX_PX = (593.0, 526.0, 466.0, 403.0, 302.0, 262.0, 190.0, 172.0, 45.0)
TABLE2_ANGLE_DEG = (-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0)


def table_system(
    x_points: Sequence[float],
    y_points: Sequence[float],
    names: Sequence[str] | None = None,
    input_name: str = "x",
    output_name: str = "y",
    resolution: int = 2001,
) -> FuzzySystem:
    """Build the 1-D Mamdani estimator of a (input points, output points) table.

    Parameters
    ----------
    x_points : (n,) float, table inputs (any order, distinct; e.g. pixel coordinates)
    y_points : (n,) float, table outputs, same order (at least two distinct values)
    names : n zone names (default :data:`ZONES` when n == 9, else ``z0``, ``z1``, ...)
    input_name, output_name : variable names of the returned system
    resolution : centroid grid points over the output universe

    Returns
    -------
    FuzzySystem with one input, one output and n rules (PatrolBot Tables 1-2; spec
    ``patrolbot.md`` §Fuzzy estimators, interpretation in the module docstring).
    """
    x = np.asarray(x_points, np.float64)
    y = np.asarray(y_points, np.float64)
    n = x.shape[0]
    if x.ndim != 1 or y.shape != x.shape or n < 2:
        raise ValueError(f"need two 1-D tables of equal length >= 2, got shapes {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("table points must be finite")
    if np.unique(x).size != n:
        raise ValueError(f"table inputs must be distinct, got {x.tolist()}")
    levels = np.unique(y)
    if levels.size < 2:
        raise ValueError(f"table outputs need at least two distinct values, got {y.tolist()}")
    if names is None:
        names = ZONES if n == len(ZONES) else tuple(f"z{i}" for i in range(n))
    names = tuple(names)
    if len(names) != n or len(set(names)) != n:
        raise ValueError(f"need {n} distinct zone names, got {names}")

    order = np.argsort(x)
    xs = x[order]
    in_terms: dict[str, Term] = {}
    for rank, i in enumerate(order):
        lo = xs[rank - 1] if rank > 0 else xs[0]
        hi = xs[rank + 1] if rank < n - 1 else xs[-1]
        if rank == 0:
            pts = (xs[0], xs[0], xs[0], hi)
        elif rank == n - 1:
            pts = (lo, xs[-1], xs[-1], xs[-1])
        else:
            pts = (lo, xs[rank], xs[rank], hi)
        in_terms[names[i]] = Term(shape="trap", points=tuple(float(p) for p in pts))

    ext = np.concatenate(([2 * levels[0] - levels[1]], levels, [2 * levels[-1] - levels[-2]]))
    out_terms: dict[str, Term] = {}
    for i in range(n):
        k = int(np.searchsorted(levels, y[i])) + 1
        out_terms[names[i]] = Term(shape="tri", points=(float(ext[k - 1]), float(ext[k]), float(ext[k + 1])))

    return FuzzySystem(
        name=f"table {input_name}->{output_name}",
        inputs={input_name: Variable(universe=(float(xs[0]), float(xs[-1])), terms=in_terms)},
        outputs={
            output_name: Variable(
                universe=(float(ext[0]), float(ext[-1])), terms=out_terms, resolution=resolution
            )
        },
        rules=[Rule(**{"if": {input_name: nm}, "then": {output_name: nm}}) for nm in names],
    )


def fit_table(samples_x: Sequence[float], samples_y: Sequence[float], n: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Fit a new n-zone table from (input, output) samples, e.g. simulator measurements.

    The n table inputs are the sample quantiles ``q = 0, 1/(n-1), ..., 1`` of ``samples_x``; each
    table output is the mean of the samples nearest to that table input (the samples whose input
    lies within half the gap to the neighbouring table inputs). This is navflow's way to give a new
    robot its own Tables 1-2 (spec ``patrolbot.md``: "offer a way to fit new tables").

    Parameters
    ----------
    samples_x : (N,) float, measured inputs (e.g. centroid pixel row, px)
    samples_y : (N,) float, true outputs (e.g. distance, m)
    n : table size (the paper's 9)

    Returns
    -------
    x_points, y_points : (n,) float64, ascending in x, ready for :func:`table_system`

    Examples
    --------
    >>> xs = np.repeat([0.0, 2.0, 4.0, 6.0, 8.0], 3)
    >>> ys = 2.0 * xs + np.tile([-1.0, 0.0, 1.0], 5)
    >>> tx, ty = fit_table(xs, ys, n=5)
    >>> tx.tolist(), ty.tolist()
    ([0.0, 2.0, 4.0, 6.0, 8.0], [0.0, 4.0, 8.0, 12.0, 16.0])
    """
    sx = np.asarray(samples_x, np.float64).ravel()
    sy = np.asarray(samples_y, np.float64).ravel()
    if sx.shape != sy.shape:
        raise ValueError(f"samples_x and samples_y differ in length: {sx.size} vs {sy.size}")
    ok = np.isfinite(sx) & np.isfinite(sy)
    sx, sy = sx[ok], sy[ok]
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    if sx.size < n:
        raise ValueError(f"need at least n={n} finite samples, got {sx.size}")
    tx = np.quantile(sx, np.linspace(0.0, 1.0, n))
    if np.unique(tx).size != n:
        raise ValueError(f"the sample inputs have fewer than {n} distinct quantiles: {tx.tolist()}")
    edges = np.concatenate(([-np.inf], 0.5 * (tx[1:] + tx[:-1]), [np.inf]))
    cell = np.searchsorted(edges, sx, side="right") - 1
    ty = np.empty(n)
    for i in range(n):
        sel = sy[cell == i]
        if sel.size == 0:
            raise ValueError(f"no sample near table input {tx[i]:.6g}")
        ty[i] = sel.mean()
    return tx, ty
