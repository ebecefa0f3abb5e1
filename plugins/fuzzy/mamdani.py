"""A general Mamdani fuzzy-inference engine with a numba kernel, configured by a pydantic model.

One engine serves every fuzzy stage of navflow: the ATRV-mini goal controller (Tsalatsanis 2007,
Sec. 4, the controller of their ref. [18]; spec ``atrv.md`` §Motion algorithm) and PatrolBot's depth
and angle estimators (Tables 1-2; spec ``patrolbot.md`` §Fuzzy estimators, built by
:mod:`plugins.fuzzy.tables`).

Inference
---------
- membership functions: trapezoids ``(a, b, c, d)`` (``mu = 1`` on ``[b, c]``, linear feet) and
  triangles ``(a, b, c)`` (a trapezoid with ``b == c``); a *shoulder* is a trapezoid whose flat top
  reaches the end of the universe (``a == b == lo`` or ``c == d == hi``);
- crisp inputs are clipped to their variable's universe (as ``skfuzzy.control`` does with
  ``clip_to_bounds=True``), so shoulders extend to +-infinity;
- a rule's strength is the ``min`` of its antecedent memberships (AND); an input a rule does not
  name is "don't care";
- implication by ``min`` (the output term is clipped at the rule strength), aggregation by ``max``
  over rules;
- defuzzification by the centroid of the aggregate, the exact centroid of its piecewise-linear
  interpolant on a uniform grid of ``resolution`` points over the output universe (the same
  segment formula as ``skfuzzy.defuzz(..., "centroid")``). When no rule fires, the output takes
  the variable's ``default``.

YAML layout
-----------
A system is a :class:`FuzzySystem`; in YAML (``FuzzySystem.from_yaml(path)``)::

    name: goal_controller
    inputs:
      heading_error:                     # variable name (used by rules and callers)
        universe: [-3.14159, 3.14159]    # [lo, hi], the variable's units
        terms:
          NB: {shape: trap, points: [-3.14159, -3.14159, -1.2, -0.4]}   # left shoulder
          Z:  {shape: tri,  points: [-0.4, 0.0, 0.4]}
          ...
    outputs:
      omega:
        universe: [-1.0, 1.0]
        resolution: 1001                 # centroid grid points (outputs only)
        default: 0.0                     # value when no rule fires
        terms: {...}
    rules:
      - if:   {heading_error: NB, distance: far}   # AND of the named inputs
        then: {v: zero, omega: NB}                 # one term per output it drives

Examples
--------
>>> sys = FuzzySystem.model_validate({
...     "inputs": {"e": {"universe": [-1, 1], "terms": {
...         "N": {"shape": "trap", "points": [-1, -1, -0.5, 0.5]},
...         "P": {"shape": "trap", "points": [-0.5, 0.5, 1, 1]}}}},
...     "outputs": {"w": {"universe": [-1, 1], "terms": {
...         "N": {"shape": "tri", "points": [-1, -0.5, 0]},
...         "P": {"shape": "tri", "points": [0, 0.5, 1]}}}},
...     "rules": [{"if": {"e": "N"}, "then": {"w": "N"}}, {"if": {"e": "P"}, "then": {"w": "P"}}]})
>>> engine = sys.compile()
>>> round(engine(e=1.0)["w"], 3)
0.5
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from nav_core.jit import njit
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = ["Term", "Variable", "Rule", "FuzzySystem", "CompiledSystem", "evaluate", "membership"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Term(_Model):
    """A linguistic term: a triangular or trapezoidal membership function (variable's units)."""

    shape: Literal["tri", "trap"] = Field(description="tri: (a, b, c); trap: (a, b, c, d)")
    points: tuple[float, ...] = Field(description="break points, non-decreasing")

    @model_validator(mode="after")
    def _check(self) -> "Term":
        n = 3 if self.shape == "tri" else 4
        if len(self.points) != n:
            raise ValueError(f"a {self.shape} term needs {n} points, got {len(self.points)}: {self.points}")
        if any(q < p for p, q in zip(self.points, self.points[1:])):
            raise ValueError(f"term points must be non-decreasing, got {self.points}")
        if not all(np.isfinite(self.points)):
            raise ValueError(f"term points must be finite, got {self.points}")
        return self

    def abcd(self) -> tuple[float, float, float, float]:
        """The trapezoid ``(a, b, c, d)`` of this term (a triangle has ``b == c``)."""
        p = self.points
        return (p[0], p[1], p[1], p[2]) if self.shape == "tri" else (p[0], p[1], p[2], p[3])


class Variable(_Model):
    """A fuzzy variable: its universe and its terms."""

    universe: tuple[float, float] = Field(description="[lo, hi] of the variable (its units)")
    terms: dict[str, Term] = Field(description="term name -> membership function")
    resolution: int = Field(1001, ge=3, le=200_001, description="output grid points (outputs only)")
    default: float = Field(float("nan"), description="output value when no rule fires (outputs only)")

    @model_validator(mode="after")
    def _check(self) -> "Variable":
        lo, hi = self.universe
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"universe must be [lo, hi] with lo < hi, got {self.universe}")
        if not self.terms:
            raise ValueError("a variable needs at least one term")
        return self


class Rule(_Model):
    """``if`` (input -> term, AND-ed by min) ``then`` (output -> term)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    if_: dict[str, str] = Field(alias="if", description="input variable -> term name")
    then: dict[str, str] = Field(description="output variable -> term name")


class FuzzySystem(_Model):
    """A Mamdani system: input and output variables and a rule table (see the module docstring)."""

    name: str = ""
    description: str = ""
    inputs: dict[str, Variable]
    outputs: dict[str, Variable]
    rules: list[Rule]

    @model_validator(mode="after")
    def _check(self) -> "FuzzySystem":
        errors = []
        if not self.inputs or not self.outputs:
            errors.append("a system needs at least one input and one output")
        for i, r in enumerate(self.rules):
            if not r.if_:
                errors.append(f"rules[{i}]: empty 'if'")
            if not r.then:
                errors.append(f"rules[{i}]: empty 'then'")
            for side, table, vars_ in (("if", r.if_, self.inputs), ("then", r.then, self.outputs)):
                for var, term in table.items():
                    if var not in vars_:
                        errors.append(f"rules[{i}].{side}: unknown variable {var!r}; known: {sorted(vars_)}")
                    elif term not in vars_[var].terms:
                        errors.append(
                            f"rules[{i}].{side}.{var}: unknown term {term!r}; known: {sorted(vars_[var].terms)}"
                        )
        for out in self.outputs:
            if not any(out in r.then for r in self.rules):
                errors.append(f"output {out!r} is driven by no rule")
        if errors:
            raise ValueError("; ".join(errors))
        return self

    @classmethod
    def from_yaml(cls, path: str | Path) -> "FuzzySystem":
        """Load a system from a YAML file (layout in the module docstring); an error is one line
        naming the file and the line (``fuzzy rule table FILE:LINE:COL: field: message``)."""
        from schemas.robot import load_model_file

        return load_model_file(path, cls, "fuzzy rule table")

    def compile(self) -> "CompiledSystem":
        """Precompute the kernel's arrays (term tables, rule indices, output MF grids)."""
        in_names = list(self.inputs)
        out_names = list(self.outputs)
        in_params, in_var, in_index = [], [], {}
        for j, name in enumerate(in_names):
            for tname, term in self.inputs[name].terms.items():
                in_index[(name, tname)] = len(in_params)
                in_params.append(term.abcd())
                in_var.append(j)
        gmax = max(v.resolution for v in self.outputs.values())
        out_grid = np.zeros((len(out_names), gmax))
        out_n = np.zeros(len(out_names), np.int32)
        out_start = np.zeros(len(out_names) + 1, np.int32)
        mfs, out_index = [], {}
        for k, name in enumerate(out_names):
            var = self.outputs[name]
            grid = np.linspace(var.universe[0], var.universe[1], var.resolution)
            out_grid[k, : var.resolution] = grid
            out_n[k] = var.resolution
            for tname, term in var.terms.items():
                out_index[(name, tname)] = len(mfs)
                row = np.zeros(gmax)
                row[: var.resolution] = membership(grid, term.abcd())
                mfs.append(row)
            out_start[k + 1] = len(mfs)
        ante = np.full((len(self.rules), len(in_names)), -1, np.int32)
        cons = np.full((len(self.rules), len(out_names)), -1, np.int32)
        for r, rule in enumerate(self.rules):
            for var, tname in rule.if_.items():
                ante[r, in_names.index(var)] = in_index[(var, tname)]
            for var, tname in rule.then.items():
                cons[r, out_names.index(var)] = out_index[(var, tname)]
        return CompiledSystem(
            input_names=tuple(in_names),
            output_names=tuple(out_names),
            in_params=np.ascontiguousarray(in_params, np.float64).reshape(-1, 4),
            in_var=np.asarray(in_var, np.int32),
            in_lo=np.array([self.inputs[n].universe[0] for n in in_names], np.float64),
            in_hi=np.array([self.inputs[n].universe[1] for n in in_names], np.float64),
            ante=ante,
            cons=cons,
            out_grid=out_grid,
            out_mf=np.ascontiguousarray(mfs, np.float64).reshape(-1, gmax),
            out_n=out_n,
            out_start=out_start,
            default=np.array([self.outputs[n].default for n in out_names], np.float64),
        )


def membership(x: np.ndarray, abcd: tuple[float, float, float, float]) -> np.ndarray:
    """Trapezoidal membership ``mu(x)`` of ``(a, b, c, d)`` (a triangle has ``b == c``).

    Parameters
    ----------
    x : (N,) float64, the variable's units
    abcd : break points, non-decreasing

    Returns
    -------
    mu : (N,) float64 in [0, 1]
    """
    x = np.ascontiguousarray(x, np.float64)
    out = np.empty_like(x)
    a, b, c, d = (float(v) for v in abcd)
    _membership_many(x, a, b, c, d, out)
    return out


@njit(cache=True)
def _trap(x, a, b, c, d):
    if b <= x <= c:
        return 1.0
    if a < x < b:
        return (x - a) / (b - a)
    if c < x < d:
        return (d - x) / (d - c)
    return 0.0


@njit(cache=True)
def _membership_many(x, a, b, c, d, out):
    for i in range(x.shape[0]):
        out[i] = _trap(x[i], a, b, c, d)


@njit(cache=True)
def _mamdani_eval(x, in_params, in_var, in_lo, in_hi, ante, cons, out_grid, out_mf, out_n, out_start,
                  default, out):
    """Mamdani min/max inference with centroid defuzzification, one row of ``x`` per sample.

    ``in_params`` (T_in, 4) trapezoids of all input terms, ``in_var`` their input index; ``ante``
    (R, n_in) / ``cons`` (R, n_out) global term indices per rule (-1: not used); ``out_mf``
    (T_out, G) output terms sampled on ``out_grid`` (n_out, G), terms of output k at rows
    ``out_start[k]:out_start[k+1]``, ``out_n[k]`` valid grid points.
    """
    n_s = x.shape[0]
    n_in_terms = in_params.shape[0]
    n_rules = ante.shape[0]
    n_in = ante.shape[1]
    n_out = cons.shape[1]
    mu = np.empty(n_in_terms)
    act = np.empty(out_mf.shape[0])
    active = np.empty(out_mf.shape[0], np.int32)
    for s in range(n_s):
        for t in range(n_in_terms):
            j = in_var[t]
            v = min(max(x[s, j], in_lo[j]), in_hi[j])
            mu[t] = _trap(v, in_params[t, 0], in_params[t, 1], in_params[t, 2], in_params[t, 3])
        act[:] = 0.0
        for r in range(n_rules):
            w = 1.0
            for j in range(n_in):
                t = ante[r, j]
                if t >= 0 and mu[t] < w:
                    w = mu[t]
            if w <= 0.0:
                continue
            for k in range(n_out):
                u = cons[r, k]
                if u >= 0 and w > act[u]:
                    act[u] = w
        for k in range(n_out):
            n_act = 0
            for u in range(out_start[k], out_start[k + 1]):
                if act[u] > 0.0:
                    active[n_act] = u
                    n_act += 1
            area = 0.0
            moment = 0.0
            y_prev = 0.0
            x_prev = 0.0
            for g in range(out_n[k]):
                y = 0.0
                for i in range(n_act):
                    u = active[i]
                    m = out_mf[u, g]
                    if act[u] < m:
                        m = act[u]
                    if m > y:
                        y = m
                xg = out_grid[k, g]
                if g > 0:
                    h = xg - x_prev
                    area += 0.5 * h * (y_prev + y)
                    moment += h * (x_prev * (2.0 * y_prev + y) + xg * (y_prev + 2.0 * y)) / 6.0
                y_prev = y
                x_prev = xg
            out[s, k] = moment / area if area > 0.0 else default[k]


@dataclass(frozen=True, eq=False)
class CompiledSystem:
    """Arrays of a :class:`FuzzySystem` ready for :func:`evaluate` (built by ``FuzzySystem.compile``)."""

    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    in_params: np.ndarray
    in_var: np.ndarray
    in_lo: np.ndarray
    in_hi: np.ndarray
    ante: np.ndarray
    cons: np.ndarray
    out_grid: np.ndarray
    out_mf: np.ndarray
    out_n: np.ndarray
    out_start: np.ndarray
    default: np.ndarray

    def __call__(self, **inputs: float) -> dict[str, float]:
        """Evaluate one sample given by input name; returns ``{output name: crisp value}``."""
        missing = set(self.input_names) - set(inputs)
        extra = set(inputs) - set(self.input_names)
        if missing or extra:
            raise ValueError(
                f"inputs must be exactly {list(self.input_names)}; missing {sorted(missing)}, extra {sorted(extra)}"
            )
        row = np.array([[float(inputs[n]) for n in self.input_names]])
        y = evaluate(self, row)[0]
        return {n: float(v) for n, v in zip(self.output_names, y)}


def evaluate(system: CompiledSystem | FuzzySystem, x: np.ndarray) -> np.ndarray:
    """Evaluate a Mamdani system on a batch of crisp inputs.

    Parameters
    ----------
    system : compiled (or uncompiled, compiled on the fly) system
    x : (N, n_inputs) or (n_inputs,) float, columns in ``system.input_names`` order, each in its
        variable's units; values outside a universe are clipped to it.

    Returns
    -------
    y : (N, n_outputs) or (n_outputs,) float64, columns in ``system.output_names`` order
        (centroid of the min-implication / max-aggregation output, spec ``patrolbot.md``
        §Fuzzy estimators; the variable's ``default`` where no rule fires).
    """
    if isinstance(system, FuzzySystem):
        system = system.compile()
    arr = np.asarray(x, np.float64)
    single = arr.ndim == 1
    arr = np.ascontiguousarray(arr.reshape(1, -1) if single else arr)
    if arr.ndim != 2 or arr.shape[1] != len(system.input_names):
        raise ValueError(f"x must have shape (N, {len(system.input_names)}), got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("fuzzy inputs must be finite")
    out = np.empty((arr.shape[0], len(system.output_names)))
    s = system
    _mamdani_eval(arr, s.in_params, s.in_var, s.in_lo, s.in_hi, s.ante, s.cons, s.out_grid, s.out_mf,
                  s.out_n, s.out_start, s.default, out)
    return out[0] if single else out
