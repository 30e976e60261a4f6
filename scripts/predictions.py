#!/usr/bin/env python3
"""How well PGMORL's improvement-prediction model foresaw what its tasks reached, and how
Algorithm 3 spread its picks, from a run's `tasks.jsonl` (`pgmorl train` writes it).

    python3 scripts/predictions.py RUN [RUN ...] [--tasks]

Per generation after the warm-up: the tasks, how many distinct parents they continued, how many
predictions came from a fitted model, and per objective the mean predicted improvement
(predicted − before), the mean achieved improvement (achieved − before) and the mean error
(achieved − predicted), all in units of that objective's spread over the run (the range of every
`before` and `achieved` value and every history node), so the objectives of one run compare. `over` is the share of
(task, objective) pairs whose achieved value fell short of the prediction. `ties` counts the picks
that added nothing to Algorithm 3's virtual archive (`gain` 0: every open candidate tied, and the
tie rule chose). `archived` counts the
tasks' policies in EP right after their generation. `far` is the mean distance of the parents
below the front of every offspring measured before their generation (`history.jsonl`; in the
same units, 0 on the front), and `r(far, err)` the correlation between a parent's distance and its tasks' mean error:
negative when the model over-predicts most for members far below the front.

With --tasks, one line per task as well. Only the Python standard library is needed.
"""

import argparse
import json
import math
import os
import sys


def load(run):
    path = os.path.join(run, "tasks.jsonl")
    try:
        with open(path) as f:
            return [json.loads(line) for line in f if line.strip()]
    except OSError as e:
        sys.exit(f"predictions.py: {path}: {e.strerror} (a run made by pgmorl train records tasks.jsonl)")
    except ValueError as e:
        sys.exit(f"predictions.py: {path}: not JSON lines ({e})")


def history(run):
    """The run's history nodes (every offspring measured), or [] without history.jsonl."""
    try:
        with open(os.path.join(run, "history.jsonl")) as f:
            return [json.loads(line) for line in f if line.strip()]
    except (OSError, ValueError):
        return []


def dominates(a, b):
    return all(x >= y for x, y in zip(a, b)) and any(x > y for x, y in zip(a, b))


def shortfall(p, front, scale):
    """How far p lies below the front: the least ε ≥ 0 (per objective, in `scale` units) to add to
    every objective of p so that no front point dominates it."""
    worst = 0.0
    for q in front:
        worst = max(worst, min((qj - pj) / s for qj, pj, s in zip(q, p, scale)))
    return worst


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def correlation(xs, ys):
    if len(xs) < 3:
        return float("nan")
    mx, my = mean(xs), mean(ys)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    sxx = sum((x - mx) ** 2 for x in xs)
    syy = sum((y - my) ** 2 for y in ys)
    return sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else float("nan")


def report(run, tasks, nodes, per_task):
    m = next((len(t["before"]) for t in tasks if t.get("before")), None)
    if m is None:
        print(f"{run}: no task with objectives")
        return
    values = [v for t in tasks for key in ("before", "achieved") if t.get(key) for v in [t[key]]]
    values += [n["objectives"] for n in nodes]
    scale = []
    for j in range(m):
        col = [v[j] for v in values]
        spread = max(col) - min(col)
        scale.append(spread if spread > 0 else 1.0)
    generations = sorted({t["generation"] for t in tasks})
    print(f"## {run}")
    print()
    print("units: each objective's spread over the run (" + ", ".join(f"{s:.4g}" for s in scale) + ")")
    print()
    head = "| gen | tasks | parents | fitted | " + " | ".join(
        f"pred Δ{j} | got Δ{j} | err {j}" for j in range(m)
    ) + " | over | ties | archived | far | r(far, err) |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    totals = {"tasks": 0, "over": 0, "pairs": 0, "archived": 0, "ties": 0, "gains": 0}
    for g in generations:
        now = [t for t in tasks if t["generation"] == g]
        seen = [n["objectives"] for n in nodes if n["generation"] < g]
        seen += [t[k] for t in tasks if t["generation"] < g for k in ("before", "achieved") if t.get(k)]
        front = [p for p in seen if not any(dominates(q, p) for q in seen)]
        chosen = [t for t in now if t.get("predicted") and t.get("before")]
        if g > 0 and chosen:
            rows = [t for t in chosen if t.get("achieved")]
            cells = []
            for j in range(m):
                pred = mean([(t["predicted"][j] - t["before"][j]) / scale[j] for t in chosen])
                got = mean([(t["achieved"][j] - t["before"][j]) / scale[j] for t in rows])
                err = mean([(t["achieved"][j] - t["predicted"][j]) / scale[j] for t in rows])
                cells += [f"{pred:+.3f}", f"{got:+.3f}", f"{err:+.3f}"]
            over = sum(1 for t in rows for j in range(m) if t["achieved"][j] < t["predicted"][j])
            pairs = len(rows) * m
            parents = {t["parent"] for t in now}
            fitted = sum(1 for t in now if t.get("model_fitted"))
            archived = sum(t.get("archived", 0) for t in now)
            gains = [t["gain"] for t in now if t.get("gain") is not None]
            ties = f"{sum(1 for x in gains if x == 0)}/{len(gains)}" if gains else "–"
            far = [shortfall(t["before"], front, scale) for t in rows]
            err_t = [mean([(t["achieved"][j] - t["predicted"][j]) / scale[j] for j in range(m)]) for t in rows]
            r = correlation(far, err_t)
            print(
                f"| {g} | {len(now)} | {len(parents)} | {fitted} | " + " | ".join(cells)
                + f" | {over}/{pairs} | {ties} | {archived} | {mean(far):.3f} | {r:+.2f} |"
            )
            totals["tasks"] += len(now)
            totals["over"] += over
            totals["pairs"] += pairs
            totals["archived"] += archived
            totals["ties"] += sum(1 for x in gains if x == 0)
            totals["gains"] += len(gains)
    if totals["pairs"]:
        print()
        print(
            f"after the warm-up: {totals['tasks']} tasks, achieved below predicted in "
            f"{totals['over']} of {totals['pairs']} (task, objective) pairs, "
            f"{totals['archived']} policies archived"
            + (f", {totals['ties']} of {totals['gains']} picks were ties" if totals["gains"] else "")
        )
    if per_task:
        print()
        print("| gen | task | parent | weight | before | predicted | gain | achieved | archived |")
        print("|---|---|---|---|---|---|---|---|---|")
        fmt = lambda v: "–" if v is None else "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
        for t in tasks:
            print(
                f"| {t['generation']} | {t['task']} | {t.get('parent')} | {fmt(t['weight'])} | "
                f"{fmt(t.get('before'))} | {fmt(t.get('predicted'))} | "
                f"{'–' if t.get('gain') is None else format(t['gain'], '.3g')} | {fmt(t.get('achieved'))} | "
                f"{t.get('archived', 0)}{' dropped' if t.get('dropped') else ''} |"
            )
    print()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", metavar="RUN")
    parser.add_argument("--tasks", action="store_true", help="also print one line per task")
    args = parser.parse_args()
    for run in args.runs:
        report(run, load(run), history(run), args.tasks)


if __name__ == "__main__":
    main()
