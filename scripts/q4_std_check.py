#!/usr/bin/env python3
"""Q4 check: does restarting TRPO's exploration at log σ = log_std_init explain a warm start's fall?

A TRPO fine-tune (Q4, `maple finetune`) starts from the warm start's policy mean, but the campaign's
build keeps no trained log σ in the meta-policy, so every fine-tune explores at exp(log_std_init) = 1,
whatever σ the policy was trained with (the search's last `policy/std` in log.jsonl: 0.45 for
HalfCheetah's LSTM). This script fine-tunes each kept cell's warm start twice on the same unseen tasks
with `maple finetune`: once as the cell's config says (log_std_init 0, σ 1), once with log_std_init set
to log of the trained σ (the mean over the meta-policy's searches of their last `policy/std`, one value
for every action dimension: the per-dimension σ is in no kept file). Copies of the cells go to a
scratch folder; the kept cells are read, never written.

    scripts/q4_std_check.py --bin /work/campaign-bin --cells docs/results/paper-scale/state/halfcheetah-trpo/runs \
        --out docs/results/paper-scale/halfcheetah-trpo/q4_std_check --scratch /tmp/q4-std \
        --plan "1:LSTM,MAPLE-R,MAPLE-P,Neighbor;2:LSTM,MAPLE-R;3:LSTM,MAPLE-R"

writes OUT.json (every curve) and OUT.md (the table).
"""

import argparse
import json
import math
import os
import shutil
import statistics as st
import subprocess
import sys

STARTS = [("lstm", "LSTM", "lstm"), ("maple-r", "MAPLE-R", "group-"), ("maple-p", "MAPLE-P", "group-"),
          ("single", "Neighbor", "single-")]


def trained_std(cell):
    """Mean over the meta-policy's searches (label prefix) of their last logged policy/std."""
    last = {}
    with open(os.path.join(cell, "log.jsonl")) as f:
        for line in f:
            d = json.loads(line)
            m = dict(d.get("metrics", []))
            if "policy/std" in m:
                last[d["run"]] = m["policy/std"]
    return last


def finetune(bin_dir, run, tasks, iterations, seed):
    done = os.path.join(run, "curves.json")
    if os.path.exists(done):  # an earlier call's, on the same settings (see main)
        return json.load(open(done))
    env = dict(os.environ, LD_LIBRARY_PATH=bin_dir)
    for f in os.listdir(run):
        if f.startswith("finetune-"):
            os.remove(os.path.join(run, f))
    out = subprocess.run([os.path.join(bin_dir, "maple"), "finetune", "--run", run, "--test-tasks", str(tasks),
                          "--iterations", str(iterations), "--seed", str(seed), "--optimizer", "trpo", "--json"],
                         env=env, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"maple finetune --run {run} failed: {out.stderr.strip().splitlines()[-1:]}")
    curves = [[p["return"] for p in curve] for curve in json.loads(out.stdout)["curves"]]
    json.dump(curves, open(done, "w"))
    return curves


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", required=True, help="folder of the build (maple, plugins, libmujoco)")
    ap.add_argument("--cells", required=True, help="folder of kept cells (<method>-trpo-N2-m40-s<seed>)")
    ap.add_argument("--out", required=True, help="path prefix of OUT.json and OUT.md")
    ap.add_argument("--scratch", required=True, help="scratch folder for the edited copies")
    every = "LSTM,MAPLE-R,MAPLE-P,Neighbor"
    ap.add_argument("--plan", default=f"1:{every};2:{every};3:{every}",
                    help="seed:start,start;seed:... (the warm starts of each seed, by name)")
    ap.add_argument("--tasks", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--task-seed", type=int, default=1, help="`maple finetune --seed`")
    a = ap.parse_args()
    os.makedirs(a.scratch, exist_ok=True)
    results = []
    plan = {}
    for part in a.plan.split(";"):
        seed, names = part.split(":")
        plan[int(seed)] = names.split(",")
    for seed, names in plan.items():
        for method, name, prefix in STARTS:
            if name not in names:
                continue
            cell = os.path.join(a.cells, f"{method}-trpo-N2-m40-s{seed}")
            stds = {k: v for k, v in trained_std(cell).items() if k.startswith(prefix)}
            sigma = st.mean(stds.values())
            for variant, log_std in (("reset", None), ("trained", math.log(sigma))):
                # A scratch copy is reused (its curves kept) only for the same tasks and length.
                run = os.path.join(a.scratch, f"{method}-s{seed}-{variant}-t{a.tasks}-i{a.iterations}-k{a.task_seed}")
                if not os.path.exists(os.path.join(run, "curves.json")):
                    shutil.rmtree(run, ignore_errors=True)
                    shutil.copytree(cell, run, ignore=shutil.ignore_patterns("snapshots*", "finetune.json"))
                cfg_path = os.path.join(run, "config.json")
                cfg = json.load(open(cfg_path))
                if log_std is not None:
                    cfg["trpo"]["log_std_init"] = log_std
                json.dump(cfg, open(cfg_path, "w"), indent=2)
                curves = finetune(a.bin, run, a.tasks, a.iterations, a.task_seed)
                print(f"seed {seed} {name} {variant} (σ {math.exp(cfg['trpo']['log_std_init']):.3f}): "
                      f"{st.mean(c[0] for c in curves):.0f} -> {st.mean(c[-1] for c in curves):.0f}", flush=True)
                results.append({"seed": seed, "start": name, "variant": variant,
                                "sigma": math.exp(cfg["trpo"]["log_std_init"]), "trained_std": stds,
                                "curves": curves})
    meta = {"what": __doc__.splitlines()[0], "plan": a.plan, "tasks": a.tasks, "iterations": a.iterations,
            "task_seed": a.task_seed, "cells": a.cells, "build": open(os.path.join(a.bin, "COMMIT")).read().strip()
            if os.path.exists(os.path.join(a.bin, "COMMIT")) else None}
    json.dump({**meta, "results": results}, open(a.out + ".json", "w"), indent=1)
    write_md(a, meta, results)


def write_md(a, meta, results):
    marks = sorted({0, 1, a.iterations // 2, a.iterations})
    lines = [f"# Q4: fine-tuning with the exploration σ reset to 1 against the trained σ",
             "",
             f"Written by `scripts/q4_std_check.py` (build {meta['build']}): `maple finetune` on {a.tasks} unseen "
             f"tasks (`--seed {a.task_seed}`, not the campaign's Q4 test tasks), {a.iterations} TRPO iterations, "
             "from each kept cell's warm start, once with the cell's `log_std_init` 0 (σ 1, what every Q4 "
             "fine-tune of the campaign does) and once with σ = the trained σ (mean over the meta-policy's "
             "searches of their last `policy/std`). Mean deterministic return over the tasks; `falls` = tasks "
             "whose return after the first update is below the start; `median change` = median absolute change of a "
             "task's return from one iteration to the next. Warm starts per seed (`--plan`): "
             f"`{a.plan}`.",
             "",
             "| seed | start | σ | " + " | ".join(f"it {m}" for m in marks) + " | end − start | falls | median change |",
             "| ---: | --- | ---: | " + " | ".join("---:" for _ in marks) + " | ---: | ---: | ---: |"]
    for r in results:
        c = r["curves"]
        means = [st.mean(t[m] for t in c) for m in marks]
        falls = sum(t[1] < t[0] for t in c)
        delta = st.median(abs(t[i + 1] - t[i]) for t in c for i in range(len(t) - 1))
        lines.append(f"| {r['seed']} | {r['start']} | {r['sigma']:.3f} | " + " | ".join(f"{m:,.0f}" for m in means)
                     + f" | {means[-1] - means[0]:+,.0f} | {falls}/{len(c)} | {delta:,.0f} |")
    lines += ["", "Per start, the mean over seeds of (end − start):", "",
              "| start | σ 1 | trained σ | difference |", "| --- | ---: | ---: | ---: |"]
    for _, name, _ in STARTS:
        g = {v: [st.mean(t[-1] - t[0] for t in r["curves"]) for r in results
                 if r["start"] == name and r["variant"] == v] for v in ("reset", "trained")}
        if g["reset"] and g["trained"]:
            lines.append(f"| {name} | {st.mean(g['reset']):+,.0f} | {st.mean(g['trained']):+,.0f} | "
                         f"{st.mean(g['trained']) - st.mean(g['reset']):+,.0f} |")
    open(a.out + ".md", "w").write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
