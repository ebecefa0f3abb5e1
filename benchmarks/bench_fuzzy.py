"""Mamdani engine speed: navflow's numba kernel vs scikit-fuzzy on the same systems, same process.

Run: ``.venv/bin/python benchmarks/bench_fuzzy.py``. Prints per-sample times and the ratio
(navflow time / skfuzzy time; < 1 means navflow is faster). Systems: the default goal controller
(2 inputs, 15 rules, 1001-point output grids) and the PatrolBot Table 1 estimator (9 rules).
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "plugins"))

from plugins.fuzzy.mamdani import FuzzySystem, evaluate  # noqa: E402
from plugins.fuzzy.tables import TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM, table_system  # noqa: E402
from plugins.navigation.goal_controller import DEFAULT_RULES  # noqa: E402
from test_fuzzy import skfuzzy_eval, skfuzzy_system  # noqa: E402


def median_time(fn, repeat=5):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def bench(name, system: FuzzySystem, x: np.ndarray) -> None:
    eng = system.compile()
    evaluate(eng, x[:2])  # compile / load the kernel
    one = x[:1]
    n_single = 200
    t_single = median_time(lambda: [evaluate(eng, one) for _ in range(n_single)]) / n_single
    t_batch = median_time(lambda: evaluate(eng, x)) / len(x)
    sim = skfuzzy_system(system)
    n_ref = 50
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_ref = median_time(lambda: skfuzzy_eval(sim, system, x[:n_ref]), repeat=3) / n_ref
    print(f"{name}: navflow single {t_single * 1e6:.1f} us, batch {t_batch * 1e6:.1f} us/sample; "
          f"skfuzzy {t_ref * 1e6:.0f} us/sample; ratio single {t_single / t_ref:.4f}, batch {t_batch / t_ref:.4f}")


def main() -> None:
    rng = np.random.default_rng(0)
    goal = FuzzySystem.from_yaml(DEFAULT_RULES)
    bench("goal controller", goal, np.column_stack([rng.uniform(-3, 3, 2000), rng.uniform(0, 5, 2000)]))
    bench("table 1 depth", table_system(TABLE1_DEPTH_CY_PX, TABLE1_DEPTH_MM), rng.uniform(120, 330, (2000, 1)))


if __name__ == "__main__":
    main()
