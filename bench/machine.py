"""A fixed workload that says how fast this machine is, printed in the benches' headers.

The sessions' machines differ: the same search of the paper case took 4.4 s through the
CLI on one and 9-12 s on another (both "AMD EPYC", 2 cores).  The whole-job targets are
seconds, so a table is read beside this score: the seconds of a pure-Python loop (the
solvers' and the search's interpreter work) and of a batched small-matrix product the
shape of the tuple search's coarse fit (numpy on one core).  Lower is faster.

    python bench/machine.py
"""
from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits


def python_s(n: int = 5_000_000) -> float:
    """Seconds of ``n`` integer additions in a Python loop."""
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i
    return time.perf_counter() - t


def numpy_s(reps: int = 40) -> float:
    """Seconds of ``reps`` batched products (96, 1296, 9) @ (96, 9, 6) and their squares summed."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(96, 1296, 9)), rng.normal(size=(96, 9, 6))
    with threadpool_limits(limits=1):
        t = time.perf_counter()
        for _ in range(reps):
            p = a @ b
            p *= p
            p.sum(axis=1)
        return time.perf_counter() - t


def score() -> str:
    """The header line: the best of three runs of each workload."""
    py, nu = min(python_s() for _ in range(3)), min(numpy_s() for _ in range(3))
    return f"machine: python loop {py:.2f} s, numpy batch {nu:.2f} s (bench/machine.py; lower is faster)"


if __name__ == "__main__":
    print(score())
