#!/usr/bin/env python3
"""A worked example of analysing a precog run with pandas and matplotlib.

    coordinator report RUN          # writes RUN/report/evaluations.csv (and its schema)
    python3 docs/examples/analyze.py RUN [--out FIGURE.png]

It loads the run-level table RUN/report/evaluations.csv with the dtypes its schema
RUN/report/evaluations.json gives, prints a per-method summary, reads each trial's
generations.csv (and logbook.csv where the run wrote one), and draws the parents' mean and best
efficacy per generation, averaged over trials, into one figure. Needs pandas and matplotlib.
"""

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

# The table format this script was written for (report::tidy::FORMAT).
TABLE_FORMAT = 2


def load_table(run: Path) -> pd.DataFrame:
    """The run-level table, each column with the pandas dtype of its schema."""
    report = run / "report"
    schema = json.loads((report / "evaluations.json").read_text())
    if schema["format"] != TABLE_FORMAT:
        sys.exit(
            f"{report / 'evaluations.csv'} has format {schema['format']}, "
            f"this script reads format {TABLE_FORMAT}"
        )
    dtypes = {c["name"]: c["pandas_dtype"] for c in schema["columns"]}
    table = pd.read_csv(report / "evaluations.csv", dtype=dtypes)
    for column in ("trial", "id", "parent_id", "generation", "age"):
        assert pd.api.types.is_integer_dtype(table[column]), (column, table[column].dtype)
    return table


def load_generations(run: Path) -> pd.DataFrame:
    """Every trial's generations.csv (the surviving parents of every generation), with method
    and trial columns added."""
    frames = []
    for method in ("precog", "afpo"):
        for trial_dir in sorted((run / method).glob("trial-*")):
            path = trial_dir / "generations.csv"
            if not path.is_file():
                continue
            frame = pd.read_csv(path)
            frame["method"] = method
            frame["trial"] = int(trial_dir.name.removeprefix("trial-"))
            frames.append(frame)
    if not frames:
        sys.exit(f"{run}: no generations.csv in any trial")
    return pd.concat(frames, ignore_index=True)


def load_logbooks(run: Path) -> pd.DataFrame | None:
    """Every trial's logbook.csv, if the run wrote them (format 3 and later)."""
    frames = []
    for method in ("precog", "afpo"):
        for trial_dir in sorted((run / method).glob("trial-*")):
            path = trial_dir / "logbook.csv"
            if path.is_file():
                frame = pd.read_csv(path)
                frame["method"] = method
                frame["trial"] = int(trial_dir.name.removeprefix("trial-"))
                frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else None


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: trials, robots, diverged robots, and the knees' mean scores."""
    knees = table[table["knee"]]
    rows = {}
    for method, robots in table.groupby("method"):
        k = knees[knees["method"] == method]
        rows[method] = {
            "trials": robots["trial"].nunique(),
            "robots": len(robots),
            "diverged": int(robots["diverged"].sum()),
            "best efficacy (m)": robots["efficacy"].max(),
            "knees": len(k),
            "knee efficacy mean (m)": k["efficacy"].mean(),
            "knee predictability mean": k["predictability"].mean(),
        }
    return pd.DataFrame(rows).T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a precog results directory")
    parser.add_argument("--out", type=Path, help="figure file [RUN/report/analyze.png]")
    args = parser.parse_args()
    table = load_table(args.run)
    generations = load_generations(args.run)

    print(f"{len(table)} evaluations in {args.run / 'report' / 'evaluations.csv'}")
    with pd.option_context("display.width", 120, "display.max_columns", 20):
        print(summary(table).to_string())
    logbooks = load_logbooks(args.run)
    if logbooks is not None:
        last = logbooks.sort_values("generation").groupby(["method", "trial"]).tail(1)
        print("\nfinal hypervolume, mean over trials:")
        print(last.groupby("method")["hypervolume"].mean().to_string())

    per_trial = generations.groupby(["method", "trial", "generation"])["efficacy"].agg(
        ["mean", "max"]
    )
    curves = per_trial.groupby(["method", "generation"]).mean()
    figure, axis = plt.subplots(figsize=(7, 4))
    for method, colour in (("precog", "tab:orange"), ("afpo", "tab:blue")):
        if method not in curves.index.get_level_values("method"):
            continue
        c = curves.loc[method]
        axis.plot(c.index, c["max"], color=colour, label=f"{method.upper()} best parent")
        axis.plot(c.index, c["mean"], color=colour, linestyle="--", label=f"{method.upper()} mean parent")
    axis.set_xlabel("generation")
    axis.set_ylabel("task efficacy (m), mean over trials")
    axis.legend()
    figure.tight_layout()
    out = args.out or args.run / "report" / "analyze.png"
    figure.savefig(out, dpi=100)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
