"""Env steps/s from Python: maple.make against gymnasium.make for the same env, and
maple's vector env (Rust threads) against Gymnasium's vector envs (and EnvPool when it
is installed), measured side by side in one run, repetitions interleaved, medians.

    scripts/setup_python.sh        # the release build (refused otherwise)
    .venv-python/bin/python scripts/bench_python.py [--env HalfCheetah-v5] [--steps 20000] \
        [--num-envs 8] [--reps 5] [--json FILE]

Wall figures need a quiet machine; the CPU time of this process per env step is
robust to other load (not for AsyncVectorEnv, whose steps run in worker processes).
Actions are drawn once from a seeded generator and replayed to every contender; an
episode that ends is reset (vector envs autoreset), so every contender steps the same
MDP. Figures go to BENCHMARKS.md with the command and the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import gymnasium
import numpy as np

import maple


def timed(n, loop):
    """(env steps/s of wall time, CPU µs of this process per env step)."""
    w0, c0 = time.perf_counter(), time.process_time()
    loop()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return n / wall, cpu / n * 1e6


def single_loop(env, actions):
    env.reset(seed=0)

    def run():
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return timed(len(actions), run)


def vector_loop(venv, actions, seeded=True):
    # EnvPool takes its seed at creation (seed=0 there) and ignores reset's.
    venv.reset(seed=0) if seeded else venv.reset()

    def run():
        for a in actions:
            venv.step(a)

    return timed(actions.shape[0] * actions.shape[1], run)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--steps", type=int, default=20000, help="env steps per repetition (single env)")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--vector-steps", type=int, default=2500, help="vector steps per repetition")
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--json", help="also write the figures as JSON here")
    a = p.parse_args()
    record = os.path.join(sys.prefix, "maple-profile")
    profile = open(record).read().strip() if os.path.exists(record) else "unknown"
    if profile != "release":
        sys.exit(f"bench_python: the installed maple is a {profile!r} build: run scripts/setup_python.sh (release) first")

    probe = gymnasium.make(a.env)
    low, high = probe.action_space.low.astype(np.float64), probe.action_space.high.astype(np.float64)
    probe.close()
    rng = np.random.default_rng(1)
    single_actions = rng.uniform(low, high, size=(a.steps, low.size))
    vec_actions = rng.uniform(low, high, size=(a.vector_steps, a.num_envs, low.size))

    single = {
        "gymnasium.make": lambda: gymnasium.make(a.env),
        "maple.make": lambda: maple.make(a.env),
        "gymnasium.make('maple/…')": lambda: gymnasium.make(f"maple/{a.env}"),
    }
    n = a.num_envs
    vector = {
        "gymnasium SyncVectorEnv": lambda: gymnasium.make_vec(a.env, num_envs=n, vectorization_mode="sync"),
        f"gymnasium AsyncVectorEnv ({n} processes)": lambda: gymnasium.make_vec(
            a.env, num_envs=n, vectorization_mode="async"
        ),
        "maple.make_vec, 1 thread": lambda: maple.make_vec(a.env, num_envs=n, threads=1),
        "maple.make_vec, 2 threads": lambda: maple.make_vec(a.env, num_envs=n, threads=2),
    }
    try:
        import envpool  # noqa: F401

        vector[f"EnvPool, {n} envs, 2 threads"] = lambda: envpool.make_gymnasium(
            a.env, num_envs=n, num_threads=2, seed=0
        )
    except ImportError:
        pass

    envs_single = {k: f() for k, f in single.items()}
    envs_vector = {k: f() for k, f in vector.items()}
    results = {k: [] for k in [*single, *vector]}
    for _ in range(a.reps):
        for k, env in envs_single.items():
            results[k].append(single_loop(env, single_actions))
        for k, venv in envs_vector.items():
            results[k].append(vector_loop(venv, vec_actions, seeded=not k.startswith("EnvPool")))
    for env in [*envs_single.values(), *envs_vector.values()]:
        env.close()

    med = {k: statistics.median(r[0] for r in v) for k, v in results.items()}
    cpu = {k: statistics.median(r[1] for r in v) for k, v in results.items()}
    base_s, base_v = med["gymnasium.make"], med["gymnasium SyncVectorEnv"]
    print(f"env {a.env}; {a.reps} repetitions, medians; machine: {os.cpu_count()} cores, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"gymnasium {gymnasium.__version__}")
    print("| contender | env steps/s (median) | min | max | vs Gymnasium | CPU µs / step (this process) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for k, v in results.items():
        base = base_s if k in single else base_v
        walls = [r[0] for r in v]
        # Worker processes' CPU is not this process's: not comparable.
        c = "n/a (worker processes)" if "Async" in k else f"{cpu[k]:.1f}"
        print(f"| {k} | {med[k]:,.0f} | {min(walls):,.0f} | {max(walls):,.0f} | {med[k] / base:.2f}× | {c} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"env": a.env, "num_envs": n, "reps": a.reps, "steps_per_s": results}, f, indent=1)


if __name__ == "__main__":
    main()
