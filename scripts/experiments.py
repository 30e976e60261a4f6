#!/usr/bin/env python3
"""PGMORL against its baselines: runs `pgmorl train` for every (problem, algorithm, seed) and prints
the final hypervolume and sparsity of the Pareto archive as mean ± sd over the seeds (markdown).

    cargo build --release -p pgmorl-trainer --bin pgmorl
    python3 scripts/experiments.py --problems hopper --algos pgmorl,ra,pfa,moead,random \\
        --seeds 1,2,3 --budget 3e6 --config trainer/configs/main-job.toml --out runs/experiments

Each run lives in OUT/PROBLEM/ALGO-SEED (a `pgmorl train` run directory). A finished run is not run
again; an unfinished one (killed, interrupted, paused) is continued with --resume, so the script can
be stopped and started again. `--time-limit MINUTES` is passed on to each run (resumable pauses).
Also writes OUT/curves.csv: problem, algo, seed, generation, train_steps, hypervolume, sparsity.
Only the Python standard library is needed.
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys


def finished(run):
    try:
        with open(os.path.join(run, "checkpoint.json")) as f:
            return json.load(f).get("finished", False)
    except (OSError, ValueError):
        return None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pgmorl", default="target/release/pgmorl")
    p.add_argument("--problems", default="hopper")
    p.add_argument("--algos", default="pgmorl,ra,pfa,moead,random")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--budget", default=None, help="training env steps per run (default: the problem's)")
    p.add_argument("--config", default=None, help="TOML settings for every run")
    p.add_argument("--time-limit", default=None, help="minutes per invocation of each run")
    p.add_argument("--out", default="runs/experiments")
    args = p.parse_args()
    problems, algos = args.problems.split(","), args.algos.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    results = {}
    curves = []
    for problem in problems:
        for algo in algos:
            if algo == "pfa" and problem == "hopper-3obj":
                continue  # PFA is a 2-objective method
            for seed in seeds:
                run = os.path.join(args.out, problem, f"{algo}-{seed}")
                state = finished(run)
                if state is None:
                    cmd = [args.pgmorl, "train", "--env", problem, "--algo", algo, "--seed", str(seed), "--out", run]
                    if args.budget:
                        cmd += ["--budget", args.budget]
                    if args.config:
                        cmd += ["--config", args.config]
                elif not state:
                    cmd = [args.pgmorl, "train", "--resume", run]
                else:
                    cmd = None
                if cmd:
                    if args.time_limit:
                        cmd += ["--time-limit", args.time_limit]
                    print("$", " ".join(cmd), flush=True)
                    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                with open(os.path.join(run, "metrics.csv")) as f:
                    rows = list(csv.DictReader(f))
                for r in rows:
                    curves.append([problem, algo, seed, r["generation"], r["train_steps"], r["hypervolume"], r["sparsity"]])
                last = rows[-1]
                results.setdefault((problem, algo), []).append(
                    (float(last["hypervolume"]), float(last["sparsity"]), int(last["archive"]), int(last["train_steps"]),
                     float(last["seconds"]), finished(run)))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "curves.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["problem", "algo", "seed", "generation", "train_steps", "hypervolume", "sparsity"])
        w.writerows(curves)

    def mean_sd(xs):
        m = sum(xs) / len(xs)
        sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
        return m, sd

    print("| problem | algorithm | runs | HV (mean ± sd) | SP (mean ± sd) | archive size | train env steps | seconds per run |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for (problem, algo), rs in results.items():
        hv, sp = mean_sd([r[0] for r in rs]), mean_sd([r[1] for r in rs])
        size = sum(r[2] for r in rs) / len(rs)
        steps = sum(r[3] for r in rs) / len(rs)
        secs = sum(r[4] for r in rs) / len(rs)
        note = "" if all(r[5] for r in rs) else " (unfinished)"
        print(f"| {problem} | {algo}{note} | {len(rs)} | {hv[0]:.4e} ± {hv[1]:.2e} | {sp[0]:.3e} ± {sp[1]:.2e} | "
              f"{size:.1f} | {steps:,.0f} | {secs:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
