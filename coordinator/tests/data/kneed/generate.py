"""Generate kneedle fixtures with the Python package `kneed` (the reference implementation).

Run from this directory once per release, each in its own virtual environment:

    python3 -m venv /tmp/kneed085 && /tmp/kneed085/bin/pip install kneed==0.8.5 numpy
    python3 -m venv /tmp/kneed090 && /tmp/kneed090/bin/pip install kneed==0.9.0 numpy
    /tmp/kneed085/bin/python generate.py && /tmp/kneed090/bin/python generate.py

Each run writes `kneed-<version>/<name>.json`, one file per curve, the same curves for every
release: {"name", "direction", "x", "y", "knee_index", "knee_y", "error", "pick_index",
"pick_found", "kneed_version"}. Every call uses S=1.0, curve="concave", interp_method="interp1d",
online=False. knee_index is the index into x (ascending) of kneed's `knee`, null when kneed finds
none; knee_y is kneed's `knee_y` (0.8.5 leaves it null for a knee at x = 0.0); error is the
message if kneed raises (none of these curves makes it raise with scipy 1.17). pick_index and
pick_found are the robot the paper's analysis keeps: the first point holding the knee's y (and,
decreasing, its x), or, when there is no knee y, the first point of highest x, with pick_found
false.
"""

import json
import os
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
    return sorted(set(front))


def fixture(out, name, direction, x, y):
    x = [float(v) for v in x]
    y = [float(v) for v in y]
    knee_index = knee_y = error = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kl = KneeLocator(x, y, S=1.0, curve="concave", direction=direction,
                             interp_method="interp1d", online=False)
        if kl.knee is not None:
            knee_index = x.index(float(kl.knee))
        if kl.knee_y is not None:
            knee_y = float(kl.knee_y)
    except ValueError as e:
        error = str(e)
    pick_index = None
    if knee_y is not None:
        pick_index = next(i for i in range(len(x)) if y[i] == knee_y
                          and (direction == "increasing" or x[i] == x[knee_index]))
    pick_found = pick_index is not None
    if not pick_found:
        pick_index = x.index(max(x))
    with open(os.path.join(out, f"{name}.json"), "w") as f:
        json.dump({"name": name, "direction": direction, "x": x, "y": y,
                   "knee_index": knee_index, "knee_y": knee_y, "error": error,
                   "pick_index": pick_index, "pick_found": pick_found,
                   "kneed_version": kneed.__version__}, f, indent=1)
        f.write("\n")
    return knee_index


def main():
    out = f"kneed-{kneed.__version__}"
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(20240611)
    found = {"increasing": 0, "decreasing": 0}
    count = {"increasing": 0, "decreasing": 0}

    def add(name, direction, x, y):
        found[direction] += fixture(out, name, direction, x, y) is not None
        count[direction] += 1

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
            add(f"{direction}-smooth-{k:02}", direction, x, y)
        # Pareto fronts of random clouds, like a trial's final population.
        for k in range(8):
            pts = []
            for _ in range(50):
                e = rng.normal(5.0, 4.0)
                if direction == "decreasing":
                    pts.append((e, float(np.clip(1.0 - 0.04 * e * e + rng.normal(0, 0.2), -2, 1))))
                else:
                    pts.append((e, float(rng.integers(0, 40))))
            x, y = zip(*pareto_front(pts, direction))
            add(f"{direction}-front-{k:02}", direction, x, y)
        # Edge cases: one, two and three points, a straight line (no knee), flat y, plateaus
        # (ties in the difference curve), a knee at x = 0.0.
        add(f"{direction}-one", direction, [2.0], [0.5])
        add(f"{direction}-two", direction, [0.0, 1.0],
            [1.0, 0.0] if direction == "decreasing" else [0.0, 1.0])
        add(f"{direction}-two-offset", direction, [1.5, 4.0],
            [0.9, 0.2] if direction == "decreasing" else [3.0, 17.0])
        for k, mid in enumerate((0.05, 0.3, 0.5, 0.7, 0.95)):
            ys = [1.0, 1.0 - mid, 0.0] if direction == "decreasing" else [0.0, mid, 1.0]
            add(f"{direction}-three-{k}", direction, [0.0, 0.3, 1.0], ys)
            add(f"{direction}-three-shifted-{k}", direction, [2.0, 2.9, 5.0], ys)
        line = np.linspace(0.0, 1.0, 9)
        add(f"{direction}-line", direction, line, 1.0 - line if direction == "decreasing" else line)
        add(f"{direction}-flat", direction, [0.5, 1.0, 2.0, 4.0], [0.7, 0.7, 0.7, 0.7])
        plateau = [0.0, 0.6, 0.6, 0.6, 0.8, 0.8, 1.0]
        add(f"{direction}-plateau", direction, np.arange(7.0) + 1.0,
            plateau if direction == "increasing" else plateau[::-1])
        add(f"{direction}-at-zero", direction, [0.0, 3.0, 3.8, 3.9, 4.7],
            [0.0, 1.0, 4.0, 12.0, 43.0] if direction == "increasing"
            else [1.0, 0.99, 0.98, 0.9, -1.0])
    # AFPO-shaped fronts: integer ages along efficacy, convex (ages grow slowly, then fast), as
    # the final fronts of precog's runs are, and concave (old robots already at mid efficacy).
    for k in range(8):
        n = int(rng.integers(3, 15))
        ages = np.sort(rng.choice(np.arange(0, 51), n, replace=False)).astype(float)
        gain = np.sort(rng.uniform(0.0, 1.0, n))
        if k % 2 == 0:
            eff = -1.0 + 7.0 * np.sqrt(gain)  # convex ages along efficacy
        else:
            eff = -1.0 + 7.0 * gain ** 3  # concave ages along efficacy
        add(f"afpo-front-{k:02}", "increasing", eff, ages)
    # PRECOG-shaped fronts with failed fits read as -1 at the efficacious end.
    for k in range(4):
        n = int(rng.integers(3, 12))
        eff = np.sort(rng.uniform(-1.0, 8.0, n))
        pred = np.sort(rng.uniform(0.5, 1.0, n))[::-1].copy()
        pred[-1] = -1.0
        add(f"precog-failed-{k:02}", "decreasing", eff, pred)
    print(out, "fronts:", count, "with a knee:", found)


if __name__ == "__main__":
    main()
