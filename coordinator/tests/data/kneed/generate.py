"""Generate kneedle fixtures with the Python package `kneed` (the reference implementation).

Run from this directory:  pip install kneed==0.9.0 numpy && python3 generate.py
Writes one JSON file per front: {"name", "direction", "x", "y", "knee_index", "kneed_version"}.
knee_index is the index into x (ascending) of kneed's knee, or null when kneed finds none.
Every call uses S=1.0, curve="concave", interp_method="interp1d", online=False.
"""

import json
import warnings

import kneed
import numpy as np
from kneed import KneeLocator


def pareto_front(points, direction):
    """Non-dominated points (maximise both coordinates after orienting y for the direction)."""
    sign = -1.0 if direction == "increasing" else 1.0  # increasing: y is a cost (like age)
    front = []
    for i, (x, y) in enumerate(points):
        dominated = any(
            (x2 >= x and sign * y2 >= sign * y and (x2 > x or sign * y2 > sign * y))
            for j, (x2, y2) in enumerate(points)
            if j != i
        )
        if not dominated:
            front.append((x, y))
    return sorted(front)


def fixture(name, direction, x, y):
    x = [float(v) for v in x]
    y = [float(v) for v in y]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kl = KneeLocator(x, y, S=1.0, curve="concave", direction=direction,
                         interp_method="interp1d", online=False)
    knee_index = None if kl.knee is None else x.index(float(kl.knee))
    with open(f"{name}.json", "w") as f:
        json.dump({"name": name, "direction": direction, "x": x, "y": y,
                   "knee_index": knee_index, "kneed_version": kneed.__version__}, f, indent=1)
        f.write("\n")
    return knee_index


def main():
    rng = np.random.default_rng(20240611)
    found = {"increasing": 0, "decreasing": 0}
    count = {"increasing": 0, "decreasing": 0}
    for direction in ("decreasing", "increasing"):
        # Smooth concave curves on uneven x.
        for k in range(8):
            n = int(rng.integers(5, 30))
            x = np.sort(rng.uniform(-2.0, 20.0, n))
            t = (x - x.min()) / (x.max() - x.min())
            p = rng.uniform(1.5, 6.0)
            if direction == "decreasing":
                y = 1.0 - t ** p  # concave, falling
            else:
                y = 1.0 - (1.0 - t) ** p  # concave, rising
            y = y * rng.uniform(0.5, 3.0) + rng.uniform(-1.0, 1.0)
            found[direction] += fixture(f"{direction}-smooth-{k:02}", direction, x, y) is not None
            count[direction] += 1
        # Pareto fronts of random clouds, like a trial's final population.
        for k in range(8):
            pts = []
            for _ in range(50):
                e = rng.normal(5.0, 4.0)
                if direction == "decreasing":
                    pts.append((e, float(np.clip(1.0 - 0.04 * e * e + rng.normal(0, 0.2), -2, 1))))
                else:
                    pts.append((e, float(rng.integers(0, 40))))
            front = pareto_front(pts, direction)
            x, y = zip(*front)
            found[direction] += fixture(f"{direction}-front-{k:02}", direction, x, y) is not None
            count[direction] += 1
        # Edge cases: two and three points, a straight line (no knee).
        fixture(f"{direction}-two", direction, [0.0, 1.0],
                [1.0, 0.0] if direction == "decreasing" else [0.0, 1.0])
        fixture(f"{direction}-three", direction, [0.0, 0.3, 1.0],
                [1.0, 0.9, 0.0] if direction == "decreasing" else [0.0, 0.9, 1.0])
        line = np.linspace(0.0, 1.0, 9)
        fixture(f"{direction}-line", direction, line,
                1.0 - line if direction == "decreasing" else line)
    print("fronts:", count, "with a knee:", found)


if __name__ == "__main__":
    main()
