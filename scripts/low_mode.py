#!/usr/bin/env python3
"""Which training tasks end in the low mode of an env's per-task returns, and where they sit.

Usage: scripts/low_mode.py EXPERIMENT_DIR [--threshold R] [--out DIR] [--json]

Reads EXPERIMENT_DIR/q1_per_task.csv and, when present, q3_per_task.csv (the CSVs that
`maple experiment q1|q3` writes: one row per cell x task with the task's group and train
return at the last iteration) and writes low_mode.md and low_mode.json into --out (default:
EXPERIMENT_DIR). A task is in the low mode when its train return is below --threshold
(default 2000: on HalfCheetah-v5 at paper scale the per-task returns of every cell are
bimodal, and the histogram in the output shows where the trough is, so the threshold can be
checked against the data it is applied to).

It answers, per seed: which tasks a lone TRPO run (Single: one search per task) leaves in the
low mode, with their task parameters; how many of them each grouped cell (MAPLE-P/R) put into
its largest group, and how many of its group runs ended in the low mode (group mean below the
threshold); what the one-policy cells (LSTM; NoGrouping-P/R, K = 1) score on those tasks; and, from
q2_per_task.csv when present, the unseen test tasks at the last snapshot: how many each cell leaves in
the low mode (the scoring files record no group for a test task).
"""
import argparse
import collections
import csv
import json
import os
import statistics as st
import sys

BIN = 250


def read(path):
    if not os.path.exists(path):
        return []
    return [r for r in csv.DictReader(open(path)) if r["split"] == "train" and r["column"] == "train_return"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--threshold", type=float, default=2000.0)
    ap.add_argument("--out")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    out = a.out or a.dir
    rows = read(os.path.join(a.dir, "q1_per_task.csv"))
    if not rows:
        sys.exit(f"error: no training-task rows in {a.dir}/q1_per_task.csv")
    # q3 adds the NoGrouping cells; its MAPLE rows are the q1 cells read back (same seeds).
    rows += [r for r in read(os.path.join(a.dir, "q3_per_task.csv")) if r["method"].startswith("nogrouping")]
    env = rows[0]["env"]
    params = [k for k in rows[0] if k not in
              ("experiment", "env", "optimizer", "method", "seed", "depth", "train_tasks", "k", "column",
               "iteration", "split", "task", "group", "return")]
    cells = collections.defaultdict(dict)  # (method, seed) -> task -> (return, group)
    task_params = {}
    for r in rows:
        if r["depth"] != "2" or r["train_tasks"] != "40":
            continue  # the base cells only (m 40, N 2), not the sweeps
        cells[(r["method"], int(r["seed"]))][int(r["task"])] = (float(r["return"]), r["group"])
        task_params[(int(r["seed"]), int(r["task"]))] = [float(r[p]) for p in params]
    thr = a.threshold
    low = lambda v: v < thr

    hist = collections.Counter(int(v // BIN) * BIN for c in cells.values() for v, _ in c.values())
    report = {"env": env, "threshold": thr, "histogram_bin": BIN,
              "histogram": {str(k): hist[k] for k in sorted(hist)}, "cells": [], "seeds": []}
    for (m, s), c in sorted(cells.items()):
        groups = collections.defaultdict(list)
        for v, g in c.values():
            groups[g].append(v)
        report["cells"].append({
            "method": m, "seed": s, "k": len(groups), "mean": st.mean(v for v, _ in c.values()),
            "low_tasks": sum(low(v) for v, _ in c.values()),
            "groups": sorted(({"size": len(v), "mean": st.mean(v), "low": low(st.mean(v))}
                              for v in groups.values()), key=lambda g: -g["size"]),
        })
    for s in sorted({s for _, s in cells}):
        single = cells.get(("single", s))
        if not single:
            continue
        lone_low = sorted(t for t, (v, _) in single.items() if low(v))
        rest = sorted(set(single) - set(lone_low))
        mean_params = lambda ts: [st.mean(task_params[(s, t)][i] for t in ts) if ts else None
                                  for i in range(len(params))]
        seed = {"seed": s, "single_low_tasks": lone_low, "params": params,
                "single_low_mean_params": mean_params(lone_low), "single_other_mean_params": mean_params(rest),
                "grouped": [], "one_policy": []}
        for m in ("maple-p", "maple-r"):
            c = cells.get((m, s))
            if not c:
                continue
            sizes = collections.Counter(g for _, g in c.values())
            big = max(sizes, key=lambda g: (sizes[g], g))
            members = {t for t, (_, g) in c.items() if g == big}
            seed["grouped"].append({
                "method": m, "largest_group_size": len(members),
                "largest_group_mean": st.mean(c[t][0] for t in members),
                "single_low_in_largest": len(members & set(lone_low)),
                "single_low_elsewhere": len(set(lone_low) - members),
            })
        for m in ("lstm", "nogrouping-p", "nogrouping-r"):
            c = cells.get((m, s))
            if not c:
                continue
            seed["one_policy"].append({
                "method": m, "on_single_low": st.mean(c[t][0] for t in lone_low) if lone_low else None,
                "on_other": st.mean(c[t][0] for t in rest) if rest else None,
                "low_tasks": sum(low(v) for v, _ in c.values()),
            })
        report["seeds"].append(seed)

    # The unseen test tasks at the last snapshot (q2_per_task.csv): how many each cell leaves in the low
    # mode, and for the grouped cells how many the classifier sends to the largest training group.
    test = collections.defaultdict(dict)  # (method, seed) -> task -> (return, group)
    last = {}
    q2 = os.path.join(a.dir, "q2_per_task.csv")
    q2rows = [r for r in csv.DictReader(open(q2))] if os.path.exists(q2) else []
    for r in q2rows:
        if r["split"] == "test" and r["column"] == "test_return":
            key = (r["method"], int(r["seed"]))
            last[key] = max(last.get(key, 0), int(r["iteration"]))
    for r in q2rows:
        key = (r["method"], int(r["seed"]))
        if r["split"] == "test" and r["column"] == "test_return" and int(r["iteration"]) == last[key]:
            test[key][int(r["task"])] = (float(r["return"]), r["group"])
    report["test"] = []
    for (m, s), c in sorted(test.items()):
        row = {"method": m, "seed": s, "iteration": last[(m, s)], "tasks": len(c),
               "mean": st.mean(v for v, _ in c.values()), "low_tasks": sum(low(v) for v, _ in c.values())}
        train = cells.get((m, s))
        if m.startswith("maple") and train:
            # The scoring files record no group for a test task, so the rows cannot say which group
            # served it; what they can say is whether this cell's largest training group ended low.
            sizes = collections.Counter(g for _, g in train.values())
            big = max(sizes, key=lambda g: (sizes[g], g))
            row["largest_group_train_mean"] = st.mean(train[t][0] for t in train if train[t][1] == big)
        report["test"].append(row)

    # Search runs that ended in the low mode, by kind of run (a group's mean below the threshold).
    kinds = collections.defaultdict(lambda: [0, 0])
    for c in report["cells"]:
        m = c["method"]
        for g in c["groups"]:
            if m == "single":
                continue
            kind = ("one policy for all 40 tasks (" + m + ")" if c["k"] == 1 and m != "single"
                    else f"{m} group of {'1-9' if g['size'] < 10 else '10-40'} tasks")
            kinds[kind][0] += g["low"]
            kinds[kind][1] += 1
        if m == "single":
            kinds["single: one task"][0] += c["low_tasks"]
            kinds["single: one task"][1] += len(cells[(m, c["seed"])])
    report["runs_in_low_mode"] = {k: {"low": v[0], "runs": v[1]} for k, v in sorted(kinds.items())}

    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "low_mode.json"), "w") as f:
        json.dump(report, f, indent=1)
    md = [f"# Low mode of the training-task returns, {env} (generated by scripts/low_mode.py)", "",
          f"A task is in the low mode when its train return (last iteration) is below {thr:g}. "
          f"Base cells only (m 40, N 2).", "", f"Histogram of every per-task train return (bins of {BIN}):", "",
          "| from | tasks |", "| ---: | ---: |"]
    md += [f"| {k} | {hist[k]} |" for k in sorted(hist)]
    md += ["", "Search runs that ended in the low mode (a group's mean return below the threshold; Single: per task):",
           "", "| kind of run | low / runs |", "| --- | ---: |"]
    md += [f"| {k} | {v['low']} / {v['runs']} |" for k, v in report["runs_in_low_mode"].items()]
    md += ["", "Per cell: K, tasks in the low mode, groups (size: mean, largest first; * = group mean in the low mode):",
           "", "| method | seed | K | mean | low tasks | groups |", "| --- | ---: | ---: | ---: | ---: | --- |"]
    for c in report["cells"]:
        gs = ", ".join(f"{g['size']}: {g['mean']:.0f}{'*' if g['low'] else ''}" for g in c["groups"])
        md.append(f"| {c['method']} | {c['seed']} | {c['k']} | {c['mean']:.0f} | {c['low_tasks']} | {gs} |")
    md += ["", "Per seed: the tasks Single leaves in the low mode, where the grouped cells put them, what one policy scores on them:", ""]
    for sd in report["seeds"]:
        fmt = lambda ps: ", ".join(f"{p} {v:.2f}" for p, v in zip(sd["params"], ps) if v is not None)
        md.append(f"- seed {sd['seed']}: Single low on {len(sd['single_low_tasks'])} of 40 tasks "
                  f"(mean {fmt(sd['single_low_mean_params'])}; the other tasks {fmt(sd['single_other_mean_params'])}).")
        for g in sd["grouped"]:
            md.append(f"  - {g['method']}: largest group {g['largest_group_size']} tasks, mean {g['largest_group_mean']:.0f}; "
                      f"holds {g['single_low_in_largest']} of Single's low tasks, {g['single_low_elsewhere']} are elsewhere.")
        for o in sd["one_policy"]:
            md.append(f"  - {o['method']}: {o['on_single_low']:.0f} on Single's low tasks, {o['on_other']:.0f} on the others; "
                      f"{o['low_tasks']} tasks in the low mode.")
    if report["test"]:
        md += ["", "Unseen test tasks at the last snapshot (q2_per_task.csv): tasks in the low mode, and for MAPLE the "
               "training mean of the cell's largest group (the scoring files record no group for a test task, so which "
               "group served each test task is not in these files):", "",
               "| method | seed | iteration | mean | low tasks | largest training group's mean |",
               "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for t in report["test"]:
            big = t.get("largest_group_train_mean")
            mark = "" if big is None else f"{big:.0f}{' (low)' if low(big) else ''}"
            md.append(f"| {t['method']} | {t['seed']} | {t['iteration']} | {t['mean']:.0f} | {t['low_tasks']} of {t['tasks']} | {mark} |")
    with open(os.path.join(out, "low_mode.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    if a.json:
        print(json.dumps(report, indent=1))
    else:
        print("\n".join(md))


if __name__ == "__main__":
    main()
