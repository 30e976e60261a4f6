#!/usr/bin/env python3
"""PGMORL against its baselines: runs `pgmorl train` for every (problem, algorithm, seed) and prints
the final hypervolume and sparsity of the Pareto archive as mean ± sd over the seeds (markdown).

    cargo build --release -p pgmorl-trainer --bin pgmorl
    python3 scripts/experiments.py --problems hopper,swimmer --algos pgmorl,ra,pfa,moead,random \\
        --seeds 1,2,3 --budget hopper=1.57e7,swimmer=4.4e6 --share-warmup --out runs/paper

With --share-warmup, each (problem, seed) has one warm-up, OUT/PROBLEM/warmup-SEED (a run paused
right after its warm-up), and every algorithm's run is forked from it with `pgmorl train
--from-warmup`: the same run the algorithm makes from scratch, at one warm-up's cost per seed.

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


def generation(run):
    """The generation a run's checkpoint stands after (None: no run there)."""
    try:
        with open(os.path.join(run, "checkpoint.json")) as f:
            return json.load(f).get("generation", 0)
    except (OSError, ValueError):
        return None


def per_problem(text):
    """`VALUE` for every problem, or `PROBLEM=VALUE,...` (problems not named get None)."""
    if text is None or "=" not in text:
        return lambda problem: text
    table = dict(item.split("=", 1) for item in text.split(","))
    return table.get


def new_run(pgmorl, problem, algo, seed, out, budgets, configs):
    cmd = [pgmorl, "train", "--env", problem, "--algo", algo, "--seed", str(seed), "--out", out]
    if budgets(problem):
        cmd += ["--budget", budgets(problem)]
    if configs(problem):
        cmd += ["--config", configs(problem)]
    return cmd


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pgmorl", default="target/release/pgmorl")
    p.add_argument("--problems", default="hopper")
    p.add_argument("--algos", default="pgmorl,ra,pfa,moead,random")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--budget", default=None,
                   help="training env steps per run, or PROBLEM=STEPS,... (default: the problem's)")
    p.add_argument("--config", default=None, help="TOML settings for every run, or PROBLEM=FILE,...")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: report the runs that exist (unfinished ones marked)")
    p.add_argument("--share-warmup", action="store_true",
                   help="one warm-up per problem and seed, forked for every algorithm (--from-warmup)")
    p.add_argument("--time-limit", default=None, help="minutes per invocation of each run")
    p.add_argument("--out", default="runs/experiments")
    args = p.parse_args()
    problems, algos = args.problems.split(","), args.algos.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    budgets, configs = per_problem(args.budget), per_problem(args.config)
    results = {}
    curves = []

    def run_cmd(cmd):
        if args.time_limit:
            cmd += ["--time-limit", args.time_limit]
        print("$", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)

    for problem in problems:
        for seed in seeds:
            for algo in algos:
                if algo == "pfa" and problem == "hopper-3obj":
                    continue  # PFA is a 2-objective method
                run = os.path.join(args.out, problem, f"{algo}-{seed}")
                state = finished(run)
                cmd = None
                if args.report_only:
                    if state is None:
                        continue
                elif state is None and args.share_warmup:
                    # One warm-up per (problem, seed), paused right after it; every algorithm
                    # forks from it (`--from-warmup`), which gives the run it would make alone.
                    warmup = os.path.join(args.out, problem, f"warmup-{seed}")
                    if generation(warmup) is None:
                        run_cmd(new_run(args.pgmorl, problem, "random", seed, warmup, budgets, configs)
                                + ["--max-generations", "1"])
                    if generation(warmup) < 1:
                        run_cmd([args.pgmorl, "train", "--resume", warmup, "--max-generations", "1"])
                    cmd = [args.pgmorl, "train", "--from-warmup", warmup, "--algo", algo, "--out", run]
                elif state is None:
                    cmd = new_run(args.pgmorl, problem, algo, seed, run, budgets, configs)
                elif not state:
                    cmd = [args.pgmorl, "train", "--resume", run]
                if cmd:
                    run_cmd(cmd)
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
