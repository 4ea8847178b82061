"""The final AFPO fronts of a precog run and the robot kneed picks on them, under readings of the
knee step that differ in which robots the front is computed on.

Usage (with kneed installed, see generate.py):  python afpo_fronts.py RUN_DIR

For every AFPO trial it reads generations.csv (the survivors of each generation with their ages)
and evaluations.csv (who was born when, from which parent), takes the survivors of the last
generation and prints, for each reading, the front size, how many interior front points lie below
the straight line from the youngest to the oldest front member (a convex front in (efficacy, age)
has all of them below), and for each curve the robot picked: its id, efficacy, age, whether kneed
found a knee.

Readings (which robots the front is computed on):
  final      the final population as it is (the paper's "final generation"; precog's);
  no-newest  the same without the robot that joined at random in the last generation.
Curves (both increasing, concave): age-over-efficacy (x = efficacy, y = age, the order of the
authors' call) and efficacy-over-age (x = age, y = efficacy, precog's default).
"""

import csv
import glob
import os
import sys
import warnings

import kneed
from kneed import KneeLocator


def front(pop):
    """Non-dominated members for (max efficacy, min age); equal points keep the newer robot."""
    def dominates(q, p):
        if q["eff"] == p["eff"] and q["age"] == p["age"]:
            return q["id"] > p["id"]
        return q["eff"] >= p["eff"] and q["age"] <= p["age"]
    out = [p for p in pop if not any(q is not p and dominates(q, p) for q in pop)]
    return sorted(out, key=lambda r: (r["eff"], r["id"]))


def knee(fr, x_key, y_key):
    """The robot the paper's analysis keeps: kneed's knee, else the highest efficacy."""
    fr = sorted(fr, key=lambda r: (r[x_key], r["id"]))
    x = [float(r[x_key]) for r in fr]
    y = [float(r[y_key]) for r in fr]
    if len(fr) >= 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kl = KneeLocator(x, y, S=1.0, curve="concave", direction="increasing")
        if kl.knee_y is not None:
            return next(r for r in fr if float(r[y_key]) == kl.knee_y), True
    return max(fr, key=lambda r: r["eff"]), False


def below_chord(fr):
    if len(fr) < 3:
        return 0, 0
    (x0, y0), (x1, y1) = (fr[0]["eff"], fr[0]["age"]), (fr[-1]["eff"], fr[-1]["age"])
    inner = fr[1:-1]
    below = sum(1 for r in inner if r["age"] < y0 + (y1 - y0) * (r["eff"] - x0) / (x1 - x0))
    return below, len(inner)


def main(run):
    print(f"kneed {kneed.__version__}; run {run}")
    for t in sorted(glob.glob(os.path.join(run, "afpo", "trial-*"))):
        gens = list(csv.DictReader(open(os.path.join(t, "generations.csv"))))
        born = {r["id"]: r for r in csv.DictReader(open(os.path.join(t, "evaluations.csv")))}
        last = max(int(r["generation"]) for r in gens)
        pop = [{"id": int(r["id"]), "eff": float(r["efficacy"]), "age": int(r["age"]),
                "newest": born[r["id"]]["parent_id"] == "" and int(born[r["id"]]["generation"]) == last}
               for r in gens if int(r["generation"]) == last]
        best = max(r["eff"] for r in pop)
        mean = sum(r["eff"] for r in pop) / len(pop)
        print(f"{os.path.basename(t)}: population {len(pop)}, best {best:.2f} m, mean {mean:.2f} m")
        for name, members in (("final", pop), ("no-newest", [r for r in pop if not r["newest"]])):
            fr = front(members)
            below, inner = below_chord(fr)
            print(f"  {name:9} front {len(fr):2} (ages {[r['age'] for r in fr]}), "
                  f"{below}/{inner} interior points below the chord")
            for curve, xk, yk in (("age-over-efficacy", "eff", "age"),
                                  ("efficacy-over-age", "age", "eff")):
                k, found = knee(fr, xk, yk)
                print(f"    {curve}: knee robot {k['id']}: {k['eff']:.2f} m, age {k['age']}, "
                      f"found {found}")


if __name__ == "__main__":
    main(sys.argv[1])
