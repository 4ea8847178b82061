"""Generate the effect-size fixtures for report/tests/report_effect.rs.

Writes cases.json next to this script: for pairs of samples (PRECOG-like x, AFPO-like y), with
and without ties, small and large, and both one-sided alternatives,
  common_language   scipy.stats.mannwhitneyu(x, y).statistic / (n1 n2), and cliffs_delta, counted
                    directly over all pairs as P(x > y) - P(x < y);
  median_difference np.median(x) - np.median(y);
  median_ci95       the percentile bootstrap of it, rewritten here from report::effect: SplitMix64
                    seeded by `seed`, x then y resampled with replacement each round, indices
                    (next >> 11) * n >> 53, 10,000 rounds, np.quantile(..., [0.025, 0.975]);
  smallest_p        scipy.stats.mannwhitneyu of completely separated samples of the same sizes;
  two_sided_p       scipy.stats.mannwhitneyu(x, y).pvalue (two-sided), and smallest_two_sided_p
                    that of the separated samples;
  tost              two one-sided Welch tests at `margin`, as scipy computes them:
                    ttest_ind(x + margin, y, equal_var=False, alternative="greater") and
                    ttest_ind(x - margin, y, equal_var=False, alternative="less");
  welch_ci90        ttest_ind(x, y, equal_var=False).confidence_interval(0.90), the interval whose
                    larger end in absolute value is the smallest margin at which TOST at 5% holds
                    (smallest_margin), and tost_p_at_smallest_margin, the TOST p there (0.05).

Run: python3 -m venv /tmp/env && /tmp/env/bin/pip install scipy numpy &&
     /tmp/env/bin/python report/tests/data/effect/generate.py
"""

import json
import pathlib

import numpy as np
import scipy
from scipy import stats

HERE = pathlib.Path(__file__).resolve().parent
rng = np.random.default_rng(29)
MASK = (1 << 64) - 1
RESAMPLES = 10_000


class SplitMix64:
    def __init__(self, seed):
        self.state = seed & MASK

    def next(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def index(self, n):
        return ((self.next() >> 11) * n) >> 53


def median_ci(x, y, seed):
    r = SplitMix64(seed)
    diffs = []
    for _ in range(RESAMPLES):
        xs = [x[r.index(len(x))] for _ in x]
        ys = [y[r.index(len(y))] for _ in y]
        diffs.append(np.median(xs) - np.median(ys))
    lo, hi = np.quantile(diffs, [0.025, 0.975])
    return [float(lo), float(hi)]


def floats(a):
    return [float(v) for v in a]


pairs = [
    ("two_two", [1.0, 2.0], [3.0, 4.0], 0.5),
    ("small_3_4", [1.5, 3.25, 7.0], [2.0, 4.5, 8.75, 9.0], 1.0),
    ("ties_5_6", [1.0, 2.0, 2.0, 3.0, 5.0], [2.0, 3.0, 3.0, 4.0, 4.0, 6.0], 0.8),
    ("knees_30_30", floats(rng.normal(5.99, 2.0, 30)), floats(rng.normal(5.39, 1.8, 30)), 1.08),
    ("backward_10_12", floats(np.append(rng.normal(4.0, 1.5, 8), [-0.89, -0.89])),
     floats(rng.normal(3.5, 1.2, 12)), 0.7),
    ("r2_9_9", floats(rng.normal(0.99, 0.005, 9)), floats(rng.normal(0.93, 0.04, 9)), 0.05),
]

cases = []
for i, (name, x, y, margin) in enumerate(pairs):
    for alternative in ("less", "greater"):
        n1, n2 = len(x), len(y)
        u = stats.mannwhitneyu(x, y, alternative=alternative).statistic
        sign = 1.0 if alternative == "greater" else -1.0
        sep_x = [sign * (n2 + k) for k in range(n1)]
        sep_y = [sign * k for k in range(n2)]
        smallest_u = stats.mannwhitneyu(sep_x, sep_y, alternative=alternative).pvalue
        gt = sum(a > b for a in x for b in y)
        lt = sum(a < b for a in x for b in y)
        seed = 100 + i
        xa, ya = np.array(x), np.array(y)
        lower = stats.ttest_ind(xa + margin, ya, equal_var=False, alternative="greater")
        upper = stats.ttest_ind(xa - margin, ya, equal_var=False, alternative="less")
        ci = stats.ttest_ind(xa, ya, equal_var=False).confidence_interval(0.90)
        smallest = max(-ci.low, ci.high)
        at = max(
            stats.ttest_ind(xa + smallest, ya, equal_var=False, alternative="greater").pvalue,
            stats.ttest_ind(xa - smallest, ya, equal_var=False, alternative="less").pvalue,
        )
        cases.append({
            "name": name,
            "alternative": alternative,
            "x": x,
            "y": y,
            "seed": seed,
            "margin": margin,
            "common_language": float(u) / (n1 * n2),
            "cliffs_delta": (gt - lt) / (n1 * n2),
            "median_difference": float(np.median(x) - np.median(y)),
            "median_ci95": median_ci(x, y, seed),
            "smallest_p": float(smallest_u),
            "tost_p_lower": float(lower.pvalue),
            "tost_p_upper": float(upper.pvalue),
            "tost_df": float(lower.df),
            "welch_ci90": [float(ci.low), float(ci.high)],
            "smallest_margin": float(smallest),
            "tost_p_at_smallest_margin": float(at),
            "two_sided_p": float(stats.mannwhitneyu(x, y).pvalue),
            "smallest_two_sided_p": float(stats.mannwhitneyu(sep_x, sep_y).pvalue),
        })

out = {"scipy": scipy.__version__, "numpy": np.__version__, "cases": cases}
(HERE / "cases.json").write_text(json.dumps(out, indent=1) + "\n")
print(f"wrote {len(cases)} cases")
