#!/usr/bin/env python3
"""Do a run's policy families keep their promise? For every run directory given: `pgmorl analyze`
with each of --split none, lineage (the default) and task, `pgmorl export` and `pgmorl verify`,
then one markdown table: families, anchors and simplices of each file, and the relative
error |F_achieved - F_predicted| / |F_predicted| at points along the continuous front (median,
90th percentile, max), at the anchors alone (the noise floor) and for halfway blends across
families.

    cargo build --release -p pgmorl-trainer --bin pgmorl
    python3 scripts/families.py runs/experiments-det/hopper/pgmorl-1 ... --deterministic-reset \\
        --episodes 1 --tolerance 1e9

--tolerance is export's --simplex-tolerance in per cent: 1e9 keeps every simplex of the analysis
(the raw blend quality), the default 2 splits or leaves out those whose probes miss by more
(--refine-depth, export's, default 2: how often a missing simplex is split at its midpoints). With
--deterministic-reset, anchors are measured and verified from PGMORL's noise-free reset (one
episode is then exact); without it, both use the noisy reset with --episodes episodes (export: the
reset the run evaluated from, unless --noisy-reset; a run trained with the deterministic reset is
then measured and verified under noise, as a robot would run it).
Each run's files go to RUN/families-check/{none,lineage,task}.pgmf (and .json). Standard library only.
"""

import argparse
import json
import os
import re
import subprocess
import sys


def sh(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out.stdout


def errors(text):
    """{group title: (n, median, p90, max)} from `pgmorl verify`'s output."""
    result, title = {}, None
    for line in text.splitlines():
        if line and not line.startswith(" ") and line.endswith(":"):
            title = line[:-1]
        m = re.search(r"relative error over (\d+) points: median ([\d.]+) %, 90th percentile ([\d.]+) %, max ([\d.]+) %", line)
        if m and title:
            result[title] = (int(m.group(1)), *map(float, m.groups()[1:]))
    return result


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    p.add_argument("--pgmorl", default="target/release/pgmorl")
    p.add_argument("--env", default=None, help="environment (default: the run's, from its checkpoint.json)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--deterministic-reset", action="store_true")
    p.add_argument("--noisy-reset", action="store_true",
                   help="export from the noisy reset although the run evaluated from the deterministic one")
    p.add_argument("--tolerance", default="2")
    p.add_argument("--refine-depth", default="2")
    p.add_argument("--points", default="20")
    p.add_argument("--split", default="none,lineage,task", help="analyze's --split modes to compare")
    args = p.parse_args()
    rows = []
    for run in args.runs:
        env = args.env
        if env is None:
            with open(os.path.join(run, "checkpoint.json")) as f:
                state = json.load(f)
            env = state["env"]
            # As `pgmorl` reads it (evolution::env_of_checkpoint): a run of the first checkpoint
            # format on a robot with contacts, of the first two on the Ant, or of the first three
            # on the Humanoid, ran with rapier's contacts.
            rigid = {"pgmorl-run-1": ("hopper", "hopper-3obj", "halfcheetah", "walker2d", "ant", "humanoid"),
                     "pgmorl-run-2": ("ant", "humanoid"),
                     "pgmorl-run-3": ("humanoid",)}
            if env in rigid.get(state.get("format"), ()):
                env += "-rapier-contacts"
        out = os.path.join(run, "families-check")
        os.makedirs(out, exist_ok=True)
        for mode in args.split.split(","):
            sh([args.pgmorl, "analyze", run, "--split", mode])
            file = os.path.join(out, f"{mode}.pgmf")
            reset = ["--deterministic-reset"] if args.deterministic_reset else []
            export_reset = ["--noisy-reset"] if args.noisy_reset else reset
            text = sh([args.pgmorl, "export", run, "--out", file, "--episodes", str(args.episodes),
                       "--simplex-tolerance", args.tolerance, "--refine-depth", args.refine_depth] + export_reset)
            m = re.search(r"(\d+) families, (\d+) anchors \((\d+) of them measured blends; (\d+) dropped as dominated\), (\d+) simplices \((\d+) left out", text)
            fams, anchors, blends, dropped, simplices, left_out = map(int, m.groups())
            v = errors(sh([args.pgmorl, "verify", file, "--env", env, "--points", args.points,
                           "--episodes", str(args.episodes)] + reset))

            def cell(title):
                if title not in v:
                    return "–"
                n, med, p90, mx = v[title]
                return f"{med:.2f} / {p90:.2f} / {mx:.2f} ({n})"

            rows.append((run, mode, fams, f"{anchors} ({blends} blends)", dropped, simplices, left_out,
                         cell("points on the continuous front"), cell("anchors alone (the noise floor)"),
                         cell("halfway blends across families")))
            print(f"{run} {mode}: done", file=sys.stderr, flush=True)
        sh([args.pgmorl, "analyze", run])  # leave the default analysis in the run
    print("| run | --split | file: families, anchors (dropped), simplices (left out) | front: median / p90 / max % (points) | anchors % | across families % |")
    print("|---|---|---|---|---|---|")
    for run, mode, fams, anchors, dropped, simplices, left_out, front, anc, across in rows:
        print(f"| {run} | {mode} | {fams}, {anchors} ({dropped}), {simplices} ({left_out}) | {front} | {anc} | {across} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
