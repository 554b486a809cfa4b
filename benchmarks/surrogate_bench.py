"""Surrogate benchmark: steady-stress throughput, 1D load clamp time, CE updates per second.

Run: ``python benchmarks/surrogate_bench.py [--n 2000000] [--repeats 7] [--out FILE]``.
Prints the figures (medians of the repeats) and writes them as JSON
(default benchmarks/out/surrogate_bench.json). Also runs the 1e6-input property
check of the CE update. Numba threads: all cores (set NUMBA_NUM_THREADS to change).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numba
import numpy as np

from surrogate import load_parameter_set
from surrogate.batch import steady_stress_units
from surrogate.bundle import HillBundle
from surrogate.params import pack
from surrogate.verify import ce_update_property_check, random_inputs


def median_time(fn, repeats):
    fn()  # warm (compilation)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2_000_000, help="evaluations per batch")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).parent / "out" / "surrogate_bench.json"))
    a = ap.parse_args(argv)
    ps = load_parameter_set()
    P = pack([ps["fast"], ps["slow"]])
    rng = np.random.default_rng(0)
    n = a.n
    lf, v, act = rng.uniform(0.8, 1.2, n), rng.uniform(-1.0, 0.5, n), rng.uniform(0.0, 1.0, n)
    idx = rng.integers(0, 2, n)
    out = np.empty(n)
    t_steady = median_time(lambda: steady_stress_units(lf, v, act, P, idx, out), a.repeats)

    lf2, lm2, dt2, a2 = random_inputs(n, 1)
    from numba import njit, prange
    from surrogate.hill import ce_update

    @njit(parallel=True)
    def updates(lf, lm, dt, a, P, idx, out):
        for i in prange(lf.shape[0]):
            out[i] = ce_update(lf[i], lm[i], dt[i], a[i], P[idx[i]])[1]

    t_ce = median_time(lambda: updates(lf2, lm2, dt2, a2, P, idx, out), a.repeats)
    # CE updates near the operating point (what an FE Newton iteration does)
    lm_iso = 0.903
    lf3 = rng.uniform(0.9, 1.0, n)
    lm3 = lm_iso + rng.uniform(-0.01, 0.01, n)
    dt3 = np.full(n, 1e-3)
    a3 = np.ones(n)
    t_ce_op = median_time(lambda: updates(lf3, lm3, dt3, a3, P, idx, out), a.repeats)

    b = HillBundle([ps["fast"]], [1.0])
    t_clamp = median_time(lambda: b.load_clamp(0.3, duration_s=0.1, dt_s=1e-4), a.repeats)
    mixed = HillBundle([ps["fast"], ps["slow"]], [0.481, 0.519])
    t_clamp2 = median_time(lambda: mixed.load_clamp(0.3, duration_s=0.1, dt_s=1e-4), a.repeats)

    prop = ce_update_property_check(1_000_000, seed=12345)
    res = {
        "threads": numba.get_num_threads(), "cpu_count": os.cpu_count(), "n": n,
        "steady_stress_unit_evals_per_s": n / t_steady,
        "ce_updates_per_s_random_inputs": n / t_ce,
        "ce_updates_per_s_near_operating_point": n / t_ce_op,
        "load_clamp_1d_ms_single_unit_1000_steps": 1e3 * t_clamp,
        "load_clamp_1d_ms_two_units_1000_steps": 1e3 * t_clamp2,
        "ce_update_property_check_1e6": prop,
        "target_steady_stress_evals_per_s": 5e7,
    }
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    for k, x in res.items():
        print(f"{k}: {x:.4g}" if isinstance(x, float) else f"{k}: {x}")
    print(f"written to {a.out}")


if __name__ == "__main__":
    main()
