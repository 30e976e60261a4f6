#!/usr/bin/env python3
"""Whole-loop throughput: morl-baselines' PGMORL against `pgmorl train`, on Hopper, for the same real
budget of training env steps, each side's env steps counted independently.

morl-baselines (PyPI `morl-baselines`, `mo-gymnasium[mujoco]`) runs in a throwaway venv:

    python3 -m venv /tmp/mbvenv && /tmp/mbvenv/bin/pip install morl-baselines "mo-gymnasium[mujoco]"
    cargo build --release -p pgmorl-trainer --bin pgmorl
    /tmp/mbvenv/bin/python scripts/morl_baselines_bench.py --pgmorl target/release/pgmorl

Both sides use the reference's PPO settings (6 tasks, 4 environments × 2,048 steps per iteration,
10 epochs × 32 minibatches, 64-64 networks) and the same short schedule: `--warmup` iterations of
warm-up, then generations of `--task` iterations, `--generations` of them. morl-baselines runs on
`mo-hopper-2obj-v5` (Gymnasium's Hopper, MuJoCo), ours on `hopper` (PGMORL's Hopper on Rapier).
Env steps are counted on the morl-baselines side by wrapping the MuJoCo env class's `step` (every
instance: training and evaluation), on ours from the run's metrics.csv (train_steps + eval_steps).
"""

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def run_morl_baselines(args):
    import gymnasium
    import mo_gymnasium  # noqa: F401  (registers the mo- environments)
    import numpy as np
    import torch

    torch.set_num_threads(args.torch_threads)
    spec = gymnasium.envs.registry[args.mb_env]
    module, name = spec.entry_point.split(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    counter = {"steps": 0}
    original = cls.step

    def counted(self, action):
        counter["steps"] += 1
        return original(self, action)

    cls.step = counted
    from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL
    from morl_baselines.single_policy.ser.mo_ppo import make_env

    algo = PGMORL(
        env_id=args.mb_env,
        origin=np.array([0.0, 0.0]),
        num_envs=4,
        pop_size=6,
        warmup_iterations=args.warmup,
        evolutionary_iterations=args.task,
        steps_per_iteration=2048,
        log=False,
        seed=args.seed,
        device="cpu",
    )
    iterations = args.warmup + args.generations * args.task
    total = iterations * 2048 * 4 * 6
    eval_env = make_env(args.mb_env, 42, 0, "PGMORL_eval_env", gamma=0.995)()
    counter["steps"] = 0
    t0 = time.time()
    algo.train(total_timesteps=total, eval_env=eval_env, ref_point=np.array([0.0, 0.0]))
    seconds = time.time() - t0
    return {"budget": total, "steps": counter["steps"], "seconds": seconds}


def run_pgmorl(args, budget):
    work = tempfile.mkdtemp(prefix="pgmorl-bench-")
    try:
        config = os.path.join(work, "bench.toml")
        with open(config, "w") as f:
            f.write(f"warmup_iterations = {args.warmup}\ntask_iterations = {args.task}\n")
        run = os.path.join(work, "run")
        cmd = [args.pgmorl, "train", "--env", "hopper", "--seed", str(args.seed), "--out", run,
               "--config", config, "--budget", str(budget)]
        t0 = time.time()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.time() - t0
        with open(os.path.join(run, "metrics.csv")) as f:
            last = list(csv.DictReader(f))[-1]
        train, evaluation = int(last["train_steps"]), int(last["eval_steps"])
        return {"budget": budget, "train_steps": train, "eval_steps": evaluation, "steps": train + evaluation,
                "seconds": float(last["seconds"]), "wall": wall}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pgmorl", default="target/release/pgmorl")
    p.add_argument("--mb-env", default="mo-hopper-2obj-v5")
    p.add_argument("--warmup", type=int, default=4)
    p.add_argument("--task", type=int, default=2)
    p.add_argument("--generations", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--skip-morl-baselines", type=str, default=None,
                   help="JSON of an earlier morl-baselines measurement instead of running it")
    p.add_argument("--json", default=None, help="write both measurements here")
    args = p.parse_args()
    if args.skip_morl_baselines:
        with open(args.skip_morl_baselines) as f:
            mb = json.load(f)["morl_baselines"]
    else:
        mb = run_morl_baselines(args)
    ours = run_pgmorl(args, mb["budget"])
    mb_rate = mb["steps"] / mb["seconds"]
    our_rate = ours["steps"] / ours["seconds"]
    print(f"schedule: warm-up {args.warmup} iterations, {args.generations} generations of {args.task}; "
          f"6 tasks x 4 envs x 2048 steps per iteration; budget {mb['budget']} training env steps")
    print(f"morl-baselines PGMORL ({args.mb_env}, torch threads {args.torch_threads}): "
          f"{mb['steps']} env steps counted in {mb['seconds']:.1f} s = {mb_rate:,.0f} env steps/s")
    print(f"pgmorl train (hopper): {ours['train_steps']} training + {ours['eval_steps']} evaluation env steps "
          f"in {ours['seconds']:.1f} s = {our_rate:,.0f} env steps/s ({ours['wall']:.1f} s wall with start-up)")
    print(f"ratio: {our_rate / mb_rate:.1f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"morl_baselines": mb, "pgmorl": ours, "ratio": our_rate / mb_rate}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
