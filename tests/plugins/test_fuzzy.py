"""The Mamdani engine and the table estimators against scikit-fuzzy (``skfuzzy.control``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pydantic import ValidationError

from plugins.fuzzy.mamdani import FuzzySystem, evaluate, membership
from plugins.fuzzy.tables import (
    TABLE1_DEPTH_CY_PX,
    TABLE1_DEPTH_MM,
    TABLE2_ANGLE_CX_PX,
    TABLE2_ANGLE_DEG,
    fit_table,
    table_system,
)
from plugins.navigation.goal_controller import DEFAULT_RULES

import skfuzzy  # noqa: E402  (a declared test dependency: missing fails, never skips)
from skfuzzy import control as ctrl  # noqa: E402


def skfuzzy_system(system: FuzzySystem):
    """The same system built with skfuzzy.control (input universes hold every break point exactly)."""
    ants, cons = {}, {}
    for name, var in system.inputs.items():
        pts = [p for t in var.terms.values() for p in t.points]
        uni = np.union1d(np.linspace(*var.universe, 801), np.clip(pts, *var.universe))
        a = ctrl.Antecedent(uni, name)
        for tname, t in var.terms.items():
            a[tname] = skfuzzy.trapmf(uni, list(t.abcd()))
        ants[name] = a
    for name, var in system.outputs.items():
        uni = np.linspace(*var.universe, var.resolution)
        c = ctrl.Consequent(uni, name, defuzzify_method="centroid")
        for tname, t in var.terms.items():
            c[tname] = skfuzzy.trapmf(uni, list(t.abcd()))
        cons[name] = c
    rules = []
    for r in system.rules:
        terms = [ants[v][t] for v, t in r.if_.items()]
        ante = terms[0]
        for t in terms[1:]:
            ante = ante & t
        rules.append(ctrl.Rule(ante, [cons[v][t] for v, t in r.then.items()]))
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)


def skfuzzy_eval(sim, system: FuzzySystem, x: np.ndarray) -> np.ndarray:
    out = np.empty((x.shape[0], len(system.outputs)))
    for i, row in enumerate(x):
        for name, val in zip(system.inputs, row):
            sim.input[name] = float(val)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.compute()
        out[i] = [sim.output[name] for name in system.outputs]
    return out


def test_membership_matches_skfuzzy_trapmf_and_trimf():
    x = np.linspace(-2, 3, 1001)
    for abcd in [(-1.0, 0.0, 0.5, 2.0), (-2.0, -2.0, 0.0, 1.0), (0.0, 1.0, 3.0, 3.0), (-1.0, 0.5, 0.5, 2.0)]:
        np.testing.assert_allclose(membership(x, abcd), skfuzzy.trapmf(x, list(abcd)), atol=1e-12)
    np.testing.assert_allclose(membership(x, (-1.0, 0.5, 0.5, 2.0)), skfuzzy.trimf(x, [-1.0, 0.5, 2.0]), atol=1e-12)


def test_goal_controller_system_matches_skfuzzy():
    system = FuzzySystem.from_yaml(DEFAULT_RULES)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, 150), rng.uniform(0.0, 5.5, 150)])
    x = np.vstack([x, [[0.0, 0.0], [np.pi, 5.0], [-np.pi, 0.0], [0.5, 1.0], [-1.2, 2.0]]])
    ours = evaluate(system.compile(), x)
    ref = skfuzzy_eval(skfuzzy_system(system), system, x)
    # v in [0, 1], omega in [-1, 1]: the only difference is skfuzzy's exact clip crossings
    np.testing.assert_allclose(ours, ref, atol=2e-4)


def test_random_three_input_system_matches_skfuzzy():
    rng = np.random.default_rng(7)
    names = ["a", "b", "c"]
    inputs = {}
    for n in names:
        peaks = np.sort(rng.uniform(-1, 1, 3))
        inputs[n] = {"universe": [-1.0, 1.0], "terms": {
            "lo": {"shape": "trap", "points": [-1.0, -1.0, float(peaks[0]), float(peaks[1])]},
            "md": {"shape": "tri", "points": [float(peaks[0]), float(peaks[1]), float(peaks[2])]},
            "hi": {"shape": "trap", "points": [float(peaks[1]), float(peaks[2]), 1.0, 1.0]}}}
    out_terms = {f"t{i}": {"shape": "tri", "points": sorted(rng.uniform(0, 10, 3).round(2).tolist())} for i in range(4)}
    out_terms["t4"] = {"shape": "trap", "points": [0.0, 2.0, 4.0, 10.0]}  # fires everywhere a rule uses it
    rules = []
    for _ in range(20):
        k = rng.integers(1, 4)
        chosen = rng.choice(names, size=k, replace=False)
        rules.append({"if": {str(n): str(rng.choice(["lo", "md", "hi"])) for n in chosen},
                      "then": {"y": str(rng.choice(list(out_terms)))}})
    rules.append({"if": {"a": "lo"}, "then": {"y": "t4"}})
    rules.append({"if": {"a": "md"}, "then": {"y": "t4"}})
    rules.append({"if": {"a": "hi"}, "then": {"y": "t4"}})
    system = FuzzySystem.model_validate({"inputs": inputs, "outputs": {"y": {"universe": [0, 10], "resolution": 2001, "terms": out_terms}}, "rules": rules})
    x = rng.uniform(-1.2, 1.2, (120, 3))
    ours = evaluate(system, x)
    ref = skfuzzy_eval(skfuzzy_system(system), system, x)
    np.testing.assert_allclose(ours, ref, atol=2e-3)


def test_no_rule_fires_gives_default_and_batch_equals_single():
    system = FuzzySystem.model_validate({
        "inputs": {"e": {"universe": [-1, 1], "terms": {"P": {"shape": "tri", "points": [0, 0.5, 1]}}}},
        "outputs": {"w": {"universe": [0, 1], "default": -7.0, "terms": {"P": {"shape": "tri", "points": [0, 0.5, 1]}}}},
        "rules": [{"if": {"e": "P"}, "then": {"w": "P"}}]})
    eng = system.compile()
    assert eng(e=-0.5)["w"] == -7.0
    assert eng(e=0.25)["w"] == pytest.approx(0.5, abs=1e-9)  # symmetric triangle clipped anywhere
    xs = np.linspace(-1, 1, 9)[:, None]
    np.testing.assert_allclose(evaluate(eng, xs)[:, 0], [eng(e=float(v))["w"] for v in xs[:, 0]])


def test_invalid_systems_are_rejected_with_names():
    base = {"inputs": {"e": {"universe": [-1, 1], "terms": {"P": {"shape": "tri", "points": [0, 0.5, 1]}}}},
            "outputs": {"w": {"universe": [0, 1], "terms": {"P": {"shape": "tri", "points": [0, 0.5, 1]}}}}}
    with pytest.raises(ValidationError, match="unknown term 'Q'"):
        FuzzySystem.model_validate({**base, "rules": [{"if": {"e": "Q"}, "then": {"w": "P"}}]})
    with pytest.raises(ValidationError, match="unknown variable 'f'"):
        FuzzySystem.model_validate({**base, "rules": [{"if": {"f": "P"}, "then": {"w": "P"}}]})
    with pytest.raises(ValidationError, match="driven by no rule"):
        FuzzySystem.model_validate({**base, "rules": []})
    with pytest.raises(ValidationError, match="non-decreasing"):
        FuzzySystem.model_validate({**base, "rules": [], "inputs": {"e": {"universe": [-1, 1], "terms": {"P": {"shape": "tri", "points": [1, 0.5, 0]}}}}})
    with pytest.raises(ValueError, match="shape"):
        evaluate(FuzzySystem.model_validate({**base, "rules": [{"if": {"e": "P"}, "then": {"w": "P"}}]}), np.zeros((3, 2)))


@pytest.mark.parametrize("xs,ys", [(TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM), (TABLE2_ANGLE_CX_PX, TABLE2_ANGLE_DEG)])
def test_table_estimator_reproduces_table_points(xs, ys):
    eng = table_system(xs, ys).compile()
    got = evaluate(eng, np.asarray(xs)[:, None])[:, 0]
    span = max(ys) - min(ys)
    np.testing.assert_allclose(got, ys, atol=1e-9 * span)
    # shoulders: beyond the table ends the end value holds
    lo, hi = min(xs), max(xs)
    y_lo, y_hi = ys[int(np.argmin(xs))], ys[int(np.argmax(xs))]
    assert eng(x=lo - 100.0)["y"] == pytest.approx(y_lo)
    assert eng(x=hi + 100.0)["y"] == pytest.approx(y_hi)


@pytest.mark.parametrize("xs,ys", [(TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM), (TABLE2_ANGLE_CX_PX, TABLE2_ANGLE_DEG)])
def test_table_estimator_between_points_matches_skfuzzy(xs, ys):
    system = table_system(xs, ys)
    q = np.linspace(min(xs), max(xs), 97)[:, None]
    ours = evaluate(system, q)
    ref = skfuzzy_eval(skfuzzy_system(system), system, q)
    span = max(ys) - min(ys)
    np.testing.assert_allclose(ours, ref, atol=1e-4 * span)
    # monotone between table points, like the tables
    order = np.argsort(xs)
    sign = np.sign(np.asarray(ys)[order][-1] - np.asarray(ys)[order][0])
    assert np.all(sign * np.diff(ours[:, 0]) >= -1e-9)


def test_table_estimator_two_rules_at_most_and_sign_convention():
    eng = table_system(TABLE2_ANGLE_CX_PX, TABLE2_ANGLE_DEG).compile()
    assert eng(x=100.0)["y"] > 0  # target in the left half: turn left (positive)
    assert eng(x=560.0)["y"] < 0
    system = table_system(TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM)
    var = system.inputs["x"]
    for v in np.linspace(110, 340, 60):
        mus = [membership(np.array([np.clip(v, *var.universe)]), t.abcd())[0] for t in var.terms.values()]
        assert sum(m > 0 for m in mus) <= 2
        assert sum(mus) == pytest.approx(1.0)


def test_fit_table_recovers_a_known_curve():
    rng = np.random.default_rng(3)
    true = lambda cy: 1.0 + 4.0 * (330.0 - cy) / 210.0  # noqa: E731  linear depth (m) vs row (px)
    cy = rng.uniform(120, 330, 4000)
    depth = true(cy) + rng.normal(0, 0.02, cy.size)
    tx, ty = fit_table(cy, depth)
    assert tx.shape == ty.shape == (9,)
    np.testing.assert_allclose(tx, np.quantile(cy, np.linspace(0, 1, 9)))
    # interior cells are symmetric around their table point: the mean equals the line there
    np.testing.assert_allclose(ty[1:-1], true(tx[1:-1]), atol=0.03)
    eng = table_system(tx, ty).compile()
    q = np.linspace(130, 320, 40)
    err = np.abs(evaluate(eng, q[:, None])[:, 0] - true(q))
    assert err.max() < 0.2


def test_fit_table_rejects_degenerate_samples():
    with pytest.raises(ValueError, match="at least n=9"):
        fit_table([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="distinct quantiles"):
        fit_table(np.ones(50), np.arange(50.0))
    with pytest.raises(ValueError, match="distinct"):
        table_system([1.0, 1.0, 2.0], [0.0, 1.0, 2.0])
