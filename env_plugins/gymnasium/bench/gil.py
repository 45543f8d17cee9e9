"""What the GIL costs: env steps/s of a Gymnasium env through maple-env-gymnasium against
Gymnasium's own loop in Python, side by side in one run (BENCHMARKS.md).

Each of the --runs rounds measures, back to back: Gymnasium's loop in this Python (1
env), then `maple bench envs` on gym:<env> (the plugin inside `maple`, a process with no Python:
1 thread, 2 threads at once, 2 processes at once). The figures are the medians of the rounds.
Both loops do the same work: uniform random actions, the first reset with seed 1, a reset with
seed 1 + t on termination or truncation (maple's loop: `maple bench envs`, cli/src/bench_envs.rs;
a Discrete action is the argmax of uniform scores, so it is uniform too). The ratios are the
medians of each round's own ratios, which drifting load from other processes disturbs less.

    .venv-python/bin/python env_plugins/gymnasium/bench/gil.py \
        --maple target/release/maple --plugin target/gymnasium/release/libmaple_env_gymnasium.so
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time

import gymnasium
import numpy as np


def gymnasium_rate(env_id: str, steps: int, seed: int = 1) -> float:
    env = gymnasium.make(env_id)
    rng = np.random.default_rng(seed)
    space = env.action_space
    discrete = isinstance(space, gymnasium.spaces.Discrete)
    if discrete:
        draws = rng.integers(0, space.n, size=steps) + space.start
    else:
        low, high = space.low, space.high
        draws = low + (high - low) * rng.random((steps, *space.shape)).astype(space.dtype)
    env.reset(seed=seed)
    start = time.perf_counter()
    for t in range(steps):
        _, _, terminated, truncated, _ = env.step(int(draws[t]) if discrete else draws[t])
        if terminated or truncated:
            env.reset(seed=seed + t)
    return steps / (time.perf_counter() - start)


def maple_rates(maple: str, plugin: str, env_id: str, steps: int) -> dict:
    out = subprocess.run(
        [maple, "bench", "envs", "--envs", f"gym:{env_id}", "--plugin", plugin,
         "--steps", str(steps), "--runs", "1", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maple", required=True)
    ap.add_argument("--plugin", required=True)
    ap.add_argument("--env", default="CartPole-v1")
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    rows = {"gym": [], "abi_1t": [], "abi_2t": [], "abi_2proc": []}
    for _ in range(a.runs):
        rows["gym"].append(gymnasium_rate(a.env, a.steps))
        m = maple_rates(a.maple, a.plugin, a.env, a.steps)
        for k in ("abi_1t", "abi_2t", "abi_2proc"):
            rows[k].append(m[k])
    med = {k: statistics.median(v) for k, v in rows.items()}
    # Ratios are taken within a round (its contenders ran back to back), then their median: on a
    # shared machine the load drifts between rounds more than within one.
    def ratio(num, den):
        return statistics.median(n / d for n, d in zip(rows[num], rows[den]))

    print("| env | Gymnasium loop (Python) | plugin 1 thread | plugin 2 threads | plugin 2 processes "
          "| 1 thread / Gymnasium | 2 threads / 1 thread | 2 processes / 1 thread |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    print(f"| {a.env} | {med['gym']:.0f} | {med['abi_1t']:.0f} | {med['abi_2t']:.0f} | "
          f"{med['abi_2proc']:.0f} | {ratio('abi_1t', 'gym'):.2f} | "
          f"{ratio('abi_2t', 'abi_1t'):.2f} | {ratio('abi_2proc', 'abi_1t'):.2f} |")
    print(f"(env steps/s: medians of {a.runs} rounds of {a.steps} steps per thread/process; ratios: "
          f"medians of the rounds' own ratios; gymnasium {gymnasium.__version__}, numpy {np.__version__})")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
