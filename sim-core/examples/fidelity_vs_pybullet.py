#!/usr/bin/env python3
"""Displacement distributions of precog's `original` episodes beside the PyBullet peer's.

    python fidelity_vs_pybullet.py PEER_SCRIPT FINAL_POSE [--seeds N] [--config JSON]
                                   [--peer-self-synapse accumulate|old] [--peer-axes raw|normalised]

PEER_SCRIPT is the PyBullet re-creation of the authors' quadruped (pybullet_quadruped.py, not
part of this repository); FINAL_POSE is the binary of sim-core's `final_pose` example
(target/release/examples/final_pose). For seeds 0..N-1 the peer draws its weights (numpy's
default_rng(seed), uniform in [-1, 1], the first 5 columns of an 8 x 8 draw), runs its 10,000-step
episode, and precog runs the same weights as an `original` genome. Printed: the mean |final x|
and the median final distance from the start in the xy plane, for both, and precog / PyBullet.

--peer-axes normalised gives the peer's hinges unit axes (the authors' URDF has (1, 0, 1) and
(0, 1, 1), which PyBullet uses unnormalised in its dynamics) to measure that quirk's share;
--peer-self-synapse old makes the peer's self-synapses read last step's value.
"""
import argparse
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile


def load_peer(path):
    spec = importlib.util.spec_from_file_location("peer", path)
    peer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peer)
    return peer


def summary(xy):
    return (statistics.mean(abs(x) for x, _ in xy),
            statistics.median(math.hypot(x, y) for x, y in xy))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("peer")
    ap.add_argument("final_pose")
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--config", default=None, help="precog EpisodeConfig fields as JSON")
    ap.add_argument("--peer-self-synapse", choices=["accumulate", "old"], default="accumulate")
    ap.add_argument("--peer-axes", choices=["raw", "normalised"], default="raw")
    ap.add_argument("--per-seed", action="store_true", help="also print every seed's final x, y")
    a = ap.parse_args()

    peer = load_peer(a.peer)
    if a.peer_axes == "normalised":
        r = repr(1 / math.sqrt(2))
        unit = {"1 0 1": f"{r} 0 {r}", "0 1 1": f"0 {r} {r}"}
        peer.JOINTS = [(n, pa, ch, xyz, unit[ax]) for (n, pa, ch, xyz, ax) in peer.JOINTS]

    tmp = tempfile.mkdtemp()
    paths, bullet = [], []
    for seed in range(a.seeds):
        r = peer.run_episode(seed, 10000, self_syn=a.peer_self_synapse)
        bullet.append((float(r["traj"][-1, 0]), float(r["traj"][-1, 1])))
        path = os.path.join(tmp, f"seed{seed}.json")
        with open(path, "w") as f:
            json.dump({"preset": "original", "weights": [[float(v) for v in row[:5]] for row in r["W"]]}, f)
        paths.append(path)
    cmd = [a.final_pose] + (["--config", a.config] if a.config else []) + paths
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    precog = [(float(x), float(y)) for _, x, y in (line.split("\t") for line in out.splitlines())]

    if a.per_seed:
        print("seed\tpybullet_x\tpybullet_y\tprecog_x\tprecog_y")
        for s, (b, p) in enumerate(zip(bullet, precog)):
            print(f"{s}\t{b[0]:.3f}\t{b[1]:.3f}\t{p[0]:.3f}\t{p[1]:.3f}")
    bx, bd = summary(bullet)
    px, pd = summary(precog)
    print(json.dumps({"seeds": a.seeds, "config": a.config, "peer_self_synapse": a.peer_self_synapse,
                      "peer_axes": a.peer_axes, "pybullet": {"mean_abs_x": bx, "median_xy": bd},
                      "precog": {"mean_abs_x": px, "median_xy": pd},
                      "ratio": {"mean_abs_x": px / bx, "median_xy": pd / bd}}))


if __name__ == "__main__":
    sys.exit(main())
