#!/usr/bin/env python3
"""Record the neuron values of the PyBullet peer's `original` controller, step by step.

    python peer_neurons.py PEER_SCRIPT --seed S --steps N [--pinned] > FILE.csv

PEER_SCRIPT is the PyBullet re-creation of the authors' quadruped (pybullet_quadruped.py, kept
outside this repository). This script imports it, runs one episode of seed S with its neuron
values recorded, and prints a CSV that sim-core's controller test reads:

    w,<5 weights>        8 rows: the genome (source row r, target columns 0..4)
    n,<9 values>         one row per step, after that step's physics: touch sensors of the
                         right, left, front, back lower leg, the torso's x, then the back, front,
                         left and right hip motor neurons

With --pinned the robot's base is fixed in place (the torso never moves, so the touch sensors
follow the legs alone). Floats are printed with repr, so they read back exactly.
"""
import argparse
import importlib.util
import sys


def load_peer(path):
    spec = importlib.util.spec_from_file_location("peer", path)
    peer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peer)
    return peer


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("peer")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--pinned", action="store_true")
    a = ap.parse_args()
    peer = load_peer(a.peer)
    if a.pinned:
        load = peer.p.loadURDF

        def load_fixed(path, *args, **kwargs):
            if "quadruped_" in str(path):
                kwargs["useFixedBase"] = True
            return load(path, *args, **kwargs)

        peer.p.loadURDF = load_fixed
    r = peer.run_episode(a.seed, a.steps, full=True)
    out = sys.stdout
    out.write(f"# python peer_neurons.py PEER --seed {a.seed} --steps {a.steps}"
              f"{' --pinned' if a.pinned else ''}\n")
    for row in r["W"][:, :5]:
        out.write("w," + ",".join(repr(float(v)) for v in row) + "\n")
    for row in r["extra"][:, :9]:
        out.write("n," + ",".join(repr(float(v)) for v in row) + "\n")


if __name__ == "__main__":
    main()
