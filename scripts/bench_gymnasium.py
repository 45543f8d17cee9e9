#!/usr/bin/env python3
"""Gymnasium's env.step rate (steps/s, one core) for the six MuJoCo v5 envs: the baseline for
`maple bench envs`. Run in the pinned venv (scripts/setup_gymnasium_venv.sh):

    .venv-gymnasium/bin/python scripts/bench_gymnasium.py [--steps 5000] [--runs 3] [--envs a,b] [--json]

Random actions from a fixed seed; resets on termination or truncation (gym.make's TimeLimit).
Prints the median of --runs.
"""
import argparse
import json
import os
import statistics
import tempfile
import time

import gymnasium as gym
import numpy as np

ENVS = ["Swimmer-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5", "Humanoid-v5", "HumanoidStandup-v5"]


def rate(env_id, steps, seed):
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    acts = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    el = time.perf_counter() - start
    env.close()
    return steps / el


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--envs", default=",".join(ENVS))
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    os.chdir(tempfile.mkdtemp(prefix="maple-bench-"))  # MuJoCo's MUJOCO_LOG.TXT lands here
    rows = {e: statistics.median(rate(e, a.steps, s) for s in range(a.runs)) for e in a.envs.split(",")}
    if a.json:
        print(json.dumps(rows, indent=2))
    else:
        for e, r in rows.items():
            print(f"| {e} | {r:.0f} |")


if __name__ == "__main__":
    main()
