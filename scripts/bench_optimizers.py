#!/usr/bin/env python3
"""Optimizer time per 1,000 samples, objective excluded, for ZOOpt and pycma:
the same measure as `maple bench optimizers`.

Setup (git-ignored venv, pinned versions):
    python3 -m venv .venv-bench
    .venv-bench/bin/pip install zoopt==0.4.2 cma==4.0.0
Run:
    .venv-bench/bin/python scripts/bench_optimizers.py --dims 10,100,1000,5000 --budget 2000 --runs 3
Prints one JSON line per (optimizer, dim) with the median over --runs.
"""
import argparse, json, statistics, time

import numpy as np


def sphere(x):
    return float(np.sum((np.asarray(x) - 0.2) ** 2))


class Timed:
    """Wraps the test function and accumulates the time spent inside it."""

    def __init__(self):
        self.t = 0.0
        self.n = 0

    def __call__(self, x):
        t0 = time.perf_counter()
        v = sphere(x)
        self.t += time.perf_counter() - t0
        self.n += 1
        return v


def run_zoopt(dim, budget, seed, sequential):
    from zoopt import Dimension, Objective, Parameter, Opt

    f = Timed()
    obj = Objective(lambda s: f(s.get_x()), Dimension(dim, [[-1, 1]] * dim, [True] * dim))
    par = Parameter(budget=budget, sequential=sequential, seed=seed)
    t0 = time.perf_counter()
    sol = Opt.min(obj, par)
    wall = time.perf_counter() - t0
    return wall, f.t, f.n, sol.get_value()


def run_cma(dim, budget, seed, diagonal):
    import cma

    f = Timed()
    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(
        [0.0] * dim, 0.5, {"seed": seed, "verbose": -9, "CMA_diagonal": diagonal, "maxfevals": budget}
    )
    while not es.stop():
        xs = es.ask()
        es.tell(xs, [f(x) for x in xs])
    wall = time.perf_counter() - t0
    return wall, f.t, f.n, es.result.fbest


RUNNERS = {
    "zoopt-sracos": lambda d, b, s: run_zoopt(d, b, s, True),
    "zoopt-racos": lambda d, b, s: run_zoopt(d, b, s, False),
    "pycma-full": lambda d, b, s: run_cma(d, b, s, False),
    "pycma-sep": lambda d, b, s: run_cma(d, b, s, True),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dims", default="10,100,1000,5000")
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--optimizers", default=",".join(RUNNERS))
    ap.add_argument("--max-full-dim", type=int, default=1000, help="skip pycma-full above this")
    a = ap.parse_args()
    for name in a.optimizers.split(","):
        for dim in map(int, a.dims.split(",")):
            if name == "pycma-full" and dim > a.max_full_dim:
                continue
            ms, best, evals = [], [], []
            for r in range(a.runs):
                wall, tobj, n, fbest = RUNNERS[name](dim, a.budget, r + 1)
                ms.append((wall - tobj) * 1e6 / max(n, 1))
                best.append(fbest)
                evals.append(n)
            print(json.dumps({"optimizer": name, "dim": dim, "budget": a.budget,
                              "evaluations": statistics.median(evals),
                              "best_value": statistics.median(best),
                              "optimizer_ms_per_1000": statistics.median(ms)}), flush=True)


if __name__ == "__main__":
    main()
