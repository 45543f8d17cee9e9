#!/usr/bin/env python3
"""Which group served each unseen test task of a MAPLE-P cell, and was it the low one?

The campaign's build records no group for a test task (its scoring files predate the `group` column of
the test rows). MAPLE-P's choice is a function of the task parameters alone (Ψ, the group classifier,
on τ), so it can be recomputed exactly from the kept meta-policy with the Python package's
`MetaPolicy.select`; MAPLE-R's needs its prototype episodes on the experiment's seeds and is not
recomputed here. Reads q2_per_task.csv (the test rows at the last snapshot, with τ) and the kept cells;
writes OUT.md and OUT.json.

    .venv-python/bin/python scripts/low_mode_test_groups.py docs/results/paper-scale/halfcheetah-trpo \\
        docs/results/paper-scale/state/halfcheetah-trpo/runs --threshold 2000

`--threshold` is the low mode's bound (scripts/low_mode.py: HalfCheetah's trough is at 2,000).
"""

import argparse
import collections
import csv
import json
import os

import maple


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the env's results folder (q2_per_task.csv)")
    ap.add_argument("cells", help="the kept cells (maple-p-trpo-N2-m40-s<seed>)")
    ap.add_argument("--threshold", type=float, required=True)
    ap.add_argument("--out", default=None, help="path prefix [RESULTS/low_mode_test_groups]")
    a = ap.parse_args()
    out = a.out or os.path.join(a.results, "low_mode_test_groups")
    rows = list(csv.DictReader(open(os.path.join(a.results, "q2_per_task.csv"))))
    params = [k for k in rows[0] if k not in
              "experiment,env,optimizer,method,seed,depth,train_tasks,k,column,iteration,split,task,group,return".split(",")]
    result = []
    for seed in sorted({r["seed"] for r in rows if r["method"] == "maple-p"}):
        mine = [r for r in rows if r["method"] == "maple-p" and r["seed"] == seed]
        last = max(int(r["iteration"]) for r in mine if r["split"] == "test")
        test = sorted((r for r in mine if r["split"] == "test" and int(r["iteration"]) == last),
                      key=lambda r: int(r["task"]))
        train = [r for r in mine if r["split"] == "train"]
        train_last = max(int(r["iteration"]) for r in train)
        train = [r for r in train if int(r["iteration"]) == train_last]
        sizes = collections.Counter(int(r["group"]) for r in train)
        group_mean = {g: sum(float(r["return"]) for r in train if int(r["group"]) == g) / n
                      for g, n in sizes.items()}
        largest = max(sizes, key=lambda g: (sizes[g], -g))
        meta = maple.MetaPolicy.load(os.path.join(a.cells, f"maple-p-trpo-N2-m40-s{seed}"))
        # The check before believing it: on the training tasks, select gives the recorded groups.
        agree = sum(meta.select({p: float(r[p]) for p in params}) == int(r["group"]) for r in train)
        tasks = []
        for r in test:
            g = meta.select({p: float(r[p]) for p in params})
            tasks.append({"task": int(r["task"]), "group": g, "return": float(r["return"]),
                          "low": float(r["return"]) < a.threshold, **{p: float(r[p]) for p in params}})
        result.append({"seed": int(seed), "iteration": last, "largest_group": largest,
                       "largest_group_train_mean": group_mean[largest], "group_sizes": dict(sizes),
                       "train_agree": agree, "train_tasks": len(train),
                       "tasks": tasks})
    json.dump({"threshold": a.threshold, "cells": result}, open(out + ".json", "w"), indent=1)
    lines = ["# MAPLE-P: the group that served each unseen test task, and the low mode", "",
             f"Written by `scripts/low_mode_test_groups.py` from `q2_per_task.csv` (test rows at the last "
             f"snapshot) and the kept meta-policies (`MetaPolicy.select`, the Python package, on each test "
             f"task's parameters: MAPLE-P's choice depends on them alone). Low mode: return below "
             f"{a.threshold:,.0f}. The largest group is the one with most training tasks; its training mean "
             "is in brackets.", "",
             "| seed | select = recorded group (train) | largest group (train mean) | test tasks it served | of them low | other test tasks | of them low |",
             "| ---: | ---: | --- | ---: | ---: | ---: | ---: |"]
    for c in result:
        big = [t for t in c["tasks"] if t["group"] == c["largest_group"]]
        rest = [t for t in c["tasks"] if t["group"] != c["largest_group"]]
        lines.append(f"| {c['seed']} | {c['train_agree']} of {c['train_tasks']} | {c['largest_group']} ({c['largest_group_train_mean']:,.0f}) | {len(big)} | "
                     f"{sum(t['low'] for t in big)} | {len(rest)} | {sum(t['low'] for t in rest)} |")
    open(out + ".md", "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
