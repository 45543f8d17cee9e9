#!/usr/bin/env python3
"""Wall time of sb3-contrib's TRPO on HalfCheetah-v5 (CPU torch), for a
side-by-side speed comparison with maple-trpo.

Setup (a git-ignored venv, pinned versions, about 4 GB with torch's CUDA
libraries: the registry we reach serves no CPU-only torch wheel; the benchmark
still runs torch on the CPU):

    python3 scripts/bench_sb3_trpo.py --setup      # creates .venv-sb3/ with PINS
    .venv-sb3/bin/python scripts/bench_sb3_trpo.py --steps 20480

Settings are sb3-contrib's defaults (n_steps 2048, one env, 64x64 tanh
actor and critic, cg_max_steps 15, n_critic_updates 10, batch 128,
target_kl 0.01), which are also maple-trpo's TrpoConfig::default(). Prints
the wall time of `learn()` and the time per 1M env steps, split into
rollout and update time through a callback.

The pins are PINS below (gymnasium and mujoco as in
scripts/requirements-gymnasium.txt).
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

PINS = [
    "stable-baselines3==2.9.2",
    "sb3-contrib==2.9.2",
    "torch==2.9.1",
    "gymnasium[mujoco]==1.4.0",
    "mujoco==3.17.0",
]
VENV = Path(__file__).resolve().parent.parent / ".venv-sb3"


def setup() -> int:
    """Create the git-ignored venv with the pinned packages (idempotent)."""
    py = VENV / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", *PINS], check=True)
    subprocess.run([str(py), "-c", "import sb3_contrib, torch, gymnasium; print('sb3-contrib', sb3_contrib.__version__, 'torch', torch.__version__, 'gymnasium', gymnasium.__version__)"], check=True)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="HalfCheetah-v5")
    ap.add_argument("--steps", type=int, default=20480, help="env steps (multiple of 2048)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--setup", action="store_true", help=f"create {VENV.name}/ with the pinned packages and exit")
    args = ap.parse_args()
    if args.setup:
        return setup()

    os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
    import gymnasium as gym
    import torch
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)

    class Timer(BaseCallback):
        """Splits learn() into rollout collection and policy/critic updates."""

        def __init__(self):
            super().__init__()
            self.rollout = 0.0
            self.rollout_cpu = 0.0
            self._t = None

        def _on_rollout_start(self):
            self._t = (time.perf_counter(), time.process_time())

        def _on_rollout_end(self):
            self.rollout += time.perf_counter() - self._t[0]
            self.rollout_cpu += time.process_time() - self._t[1]

        def _on_step(self):
            return True

    env = gym.make(args.env)
    model = TRPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    timer = Timer()
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=args.steps, callback=timer)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    steps = model.num_timesteps
    per_m = wall * 1e6 / steps
    update = wall - timer.rollout
    out = {
        "env": args.env,
        "steps": steps,
        "wall_s": round(wall, 3),
        "s_per_1M_steps": round(per_m, 1),
        "rollout_s_per_1M_steps": round(timer.rollout * 1e6 / steps, 1),
        "update_s_per_1M_steps": round(update * 1e6 / steps, 1),
        "update_ms_per_iteration": round(1e3 * update / max(1, steps // model.n_steps), 1),
        # CPU time (all threads of the process): fairer than wall time on a shared machine.
        "cpu_s_per_1M_steps": round(cpu * 1e6 / steps, 1),
        "update_cpu_ms_per_iteration": round(
            1e3 * (cpu - timer.rollout_cpu) / max(1, steps // model.n_steps), 1
        ),
        "torch": torch.__version__,
        "threads": args.threads,
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>26}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
