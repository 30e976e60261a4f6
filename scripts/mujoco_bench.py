#!/usr/bin/env python3
"""Control steps per second of MuJoCo's own MO-Gymnasium robots beside the Rust (Rapier) ones.

Runs on the same machine in the same run, alternating MuJoCo and Rust per environment and keeping
the best of `--repeats` measurements of each (the fairest figure on a shared, noisy machine).

Setup (throwaway venv, never committed):
    python3 -m venv /tmp/mjvenv && /tmp/mjvenv/bin/pip install mujoco mo-gymnasium imageio packaging
    cargo build --release -p pgmorl-envs --bin envbench
    /tmp/mjvenv/bin/python scripts/mujoco_bench.py --envbench target/release/envbench

`--baseline OTHER_ENVBENCH` also measures a second build (e.g. before a change) in the same rounds, so
that before/after ratios come from the same moment of a shared machine; `--envbench-arg` and
`--baseline-arg` pass extra arguments to either (`--baseline target/release/envbench
--baseline-arg=--rapier-contacts`: the planar robots' default, MuJoCo's soft contacts, beside rapier's).

Both sides step with uniform random actions in [-1, 1] and reset on termination or truncation.
MuJoCo's numbers include Gymnasium's Python step overhead, which is how RL code uses it.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

# Rust registry name -> MO-Gymnasium id of the same robot.
PAIRS = [
    ("hopper", "mo-hopper-2obj-v5"),
    ("hopper-3obj", "mo-hopper-v5"),
    ("halfcheetah", "mo-halfcheetah-v5"),
    ("walker2d", "mo-walker2d-v5"),
    ("swimmer", "mo-swimmer-v5"),
    ("ant", "mo-ant-2obj-v5"),
    ("humanoid", "mo-humanoid-v5"),
]


def mujoco_steps_per_s(env_id, seconds):
    import numpy as np
    import mo_gymnasium as mo_gym

    env = mo_gym.make(env_id)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    acts = rng.uniform(-1.0, 1.0, size=(4096, env.action_space.shape[0])).astype(np.float32)
    acts = np.clip(acts, low, high)
    env.reset(seed=0)
    for i in range(200):
        _, _, term, trunc, _ = env.step(acts[i])
        if term or trunc:
            env.reset()
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i in range(256):
            _, _, term, trunc, _ = env.step(acts[(steps + i) % 4096])
            if term or trunc:
                env.reset()
        steps += 256
    elapsed = time.perf_counter() - start
    return steps / elapsed, float(env.unwrapped.dt)


def rust_row(envbench, name, seconds, extra=()):
    out = subprocess.run(
        [envbench, "--only", name, "--seconds", str(seconds), "--json", *extra],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    rows = json.loads(out)
    return rows[0] if rows else {"env": name, "available": False}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envbench", default=os.path.join("target", "release", "envbench"))
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", help="a second envbench binary measured in the same rounds")
    ap.add_argument("--json", help="also write the table to this JSON file")
    ap.add_argument("--envbench-arg", action="append", default=[],
                    help="an extra argument for --envbench (not the baseline), e.g. --envbench-arg=--rapier-contacts")
    ap.add_argument("--baseline-arg", action="append", default=[],
                    help="an extra argument for --baseline, e.g. --baseline-arg=--rapier-contacts (the same build "
                         "with rapier's contacts beside its default, MuJoCo's)")
    ap.add_argument("--only", help="comma-separated Rust env names (default: all pairs)")
    args = ap.parse_args()
    args.envbench = os.path.abspath(args.envbench)
    baseline = os.path.abspath(args.baseline) if args.baseline else None
    json_path = os.path.abspath(args.json) if args.json else None
    # MuJoCo writes MUJOCO_LOG.TXT into the working directory on model warnings; keep it out of the repo.
    os.chdir(tempfile.gettempdir())

    table = []
    only = set(args.only.split(",")) if args.only else None
    for name, env_id in PAIRS:
        if only and name not in only:
            continue
        best_mj, best_rs, best_base, mj_dt, rs_row = 0.0, 0.0, 0.0, None, None
        for _ in range(args.repeats):
            sps, mj_dt = mujoco_steps_per_s(env_id, args.seconds)
            best_mj = max(best_mj, sps)
            rs_row = rust_row(args.envbench, name, args.seconds, args.envbench_arg)
            if not rs_row.get("available"):
                break
            best_rs = max(best_rs, rs_row["steps_per_s"])
            if baseline:
                base_row = rust_row(baseline, name, args.seconds, args.baseline_arg)
                if base_row.get("available"):
                    best_base = max(best_base, base_row["steps_per_s"])
        row = {"env": name, "mujoco_id": env_id, "mujoco_steps_per_s": round(best_mj), "mujoco_control_dt": mj_dt}
        if rs_row and rs_row.get("available"):
            row.update(
                rust_steps_per_s=round(best_rs),
                rust_control_dt=rs_row["control_dt"],
                ratio=best_rs / best_mj,
                sim_time_ratio=(best_rs * rs_row["control_dt"]) / (best_mj * mj_dt),
            )
            if best_base > 0.0:
                row.update(baseline_steps_per_s=round(best_base), baseline_ratio=best_base / best_mj)
        table.append(row)
        print_row(row)
        sys.stdout.flush()
    if args.json:
        with open(json_path, "w") as f:
            json.dump(table, f, indent=1)


def print_row(r):
    if "rust_steps_per_s" in r:
        print(
            f"{r['env']:<12} {r['mujoco_id']:<18} MuJoCo {r['mujoco_steps_per_s']:>7} steps/s (dt {r['mujoco_control_dt']:.3f})"
            f"  Rust {r['rust_steps_per_s']:>7} steps/s (dt {r['rust_control_dt']:.3f})"
            f"  ratio {r['ratio']:.2f}x  (simulated time {r['sim_time_ratio']:.2f}x)"
            + (
                f"  baseline {r['baseline_steps_per_s']:>7} steps/s, ratio {r['baseline_ratio']:.2f}x"
                if "baseline_steps_per_s" in r
                else ""
            )
        )
    else:
        print(f"{r['env']:<12} {r['mujoco_id']:<18} MuJoCo {r['mujoco_steps_per_s']:>7} steps/s  Rust: not built yet")


if __name__ == "__main__":
    main()
