"""Generate the statistics fixtures for coordinator/tests/report_stats.rs.

Writes, next to this script:
  cases.json             scipy.stats.mannwhitneyu(x, y, alternative=...) (method="auto",
                         use_continuity=True: scipy's defaults) on sample pairs with and without
                         ties, small (exact) and large (normal approximation), both one-sided
                         alternatives the report uses.
  t_intervals.json       scipy.stats.t.interval(0.95, n-1, loc=mean, scale=sem) for samples,
                         and scipy.stats.t.ppf(0.975, df) for a range of degrees of freedom.

Run: python3 -m venv /tmp/env && /tmp/env/bin/pip install scipy numpy &&
     /tmp/env/bin/python report/tests/data/mannwhitney/generate.py
"""

import json
import pathlib

import numpy as np
import scipy
from scipy import stats

HERE = pathlib.Path(__file__).resolve().parent
rng = np.random.default_rng(20240613)


def floats(a):
    return [float(v) for v in a]


pairs = []


def add(name, x, y):
    pairs.append((name, floats(x), floats(y)))


# Small, no ties: scipy's auto method picks the exact distribution.
add("small_3_4", [1.5, 3.25, 7.0], [2.0, 4.5, 8.75, 9.0])
add("small_5_5", rng.normal(14.5, 5, 5), rng.normal(17.2, 5, 5))
add("small_8_8", rng.normal(0.97, 0.02, 8), rng.normal(0.80, 0.15, 8))
add("small_1_1", [0.3], [0.7])
add("small_1_6", [5.0], [1.0, 2.0, 3.0, 4.0, 6.0, 7.0])
add("exact_5_30", rng.normal(10, 3, 5), rng.normal(12, 3, 30))
add("exact_8_40", rng.normal(0.9, 0.05, 8), rng.normal(0.85, 0.05, 40))
add("exact_separated_6_7", [1, 2, 3, 4, 5, 6], [10, 11, 12, 13, 14, 15, 16])
# Large, no ties: normal approximation with continuity correction.
add("large_9_9", rng.normal(0, 1, 9), rng.normal(0.5, 1, 9))
add("large_30_30", rng.normal(14.55, 6, 30), rng.normal(17.21, 6, 30))
add("large_30_30_pred", np.clip(rng.normal(0.972, 0.03, 30), 0, 1), rng.normal(0.797, 0.2, 30))
add("large_12_50", rng.normal(3, 2, 12), rng.normal(2.5, 2, 50))
# Ties: normal approximation with tie correction, whatever the size.
add("ties_small_4_5", [1.0, 2.0, 2.0, 3.0], [2.0, 3.0, 3.0, 4.0, 5.0])
add("ties_small_3_3_all_equal_but_one", [1.0, 1.0, 1.0], [1.0, 1.0, 2.0])
add("ties_large_30_30", np.round(rng.normal(0.9, 0.1, 30), 1), np.round(rng.normal(0.85, 0.1, 30), 1))
add("ties_large_20_25_ints", rng.integers(0, 6, 20), rng.integers(1, 7, 25))
add("ties_cross_8_9", [0.99, 0.99, 0.98, 0.97, 1.0, 1.0, 0.95, 0.99], [0.99, 0.8, 0.7, 0.99, 0.6, 1.0, 0.5, 0.9, 0.85])

cases = []
for name, x, y in pairs:
    for alternative in ("less", "greater"):
        res = stats.mannwhitneyu(x, y, alternative=alternative)
        xy = np.concatenate([x, y])
        ties = len(np.unique(xy)) < len(xy)
        method = "asymptotic" if (len(x) > 8 and len(y) > 8) or ties else "exact"
        cases.append(
            {
                "name": name,
                "alternative": alternative,
                "x": x,
                "y": y,
                "method": method,
                "u": float(res.statistic),
                "p": float(res.pvalue),
            }
        )

(HERE / "cases.json").write_text(
    json.dumps({"scipy": scipy.__version__, "cases": cases}, indent=1) + "\n"
)

samples = [
    [14.55],
    [1.0, 2.0],
    [17.21, 14.55, 9.88],
    floats(rng.normal(10, 2, 5)),
    floats(rng.normal(0.9, 0.05, 10)),
    floats(rng.normal(15, 6, 30)),
    [3.0, 3.0, 3.0, 3.0],
]
intervals = []
for s in samples:
    a = np.asarray(s)
    n = len(a)
    mean = float(a.mean())
    if n > 1:
        sem = float(stats.sem(a))
        lo, hi = stats.t.interval(0.95, n - 1, loc=mean, scale=sem) if sem > 0 else (mean, mean)
        lo, hi = float(lo), float(hi)
        std = float(a.std(ddof=1))
    else:
        lo = hi = None
        std = None
    intervals.append({"sample": s, "mean": mean, "std": std, "low": lo, "high": hi})
ppf = [{"df": df, "q": 0.975, "t": float(stats.t.ppf(0.975, df))} for df in (1, 2, 3, 4, 5, 7, 9, 10, 14, 29, 49, 100, 1000)]

(HERE / "t_intervals.json").write_text(
    json.dumps({"scipy": scipy.__version__, "intervals": intervals, "ppf": ppf}, indent=1) + "\n"
)
print(f"{len(cases)} Mann-Whitney cases, {len(intervals)} intervals, {len(ppf)} quantiles")
