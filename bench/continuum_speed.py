"""Speed of the continuum solver (issues 2, 9): CPU times and ratios measured in ONE run.

For each problem -- FD Nz = 201 and 1601, Chebyshev Nz = 201; iCIDR from IC (5.7),
t in [0, 20] (fig. 7) and mu(I),Phi(I) from IC (3.16) until it blows up (fig. 3, t_end =
0.5) -- three solvers on the same case:

* ``new``:      ``continuum.solve`` with the default integrator (CVODE if installed);
* ``baseline``: today's solver frozen (``bench/baseline.py``: the package at commit
  a3782a1, scipy BDF + LAPACK band LU through private attributes, unfused right-hand side);
* ``scipy``:    ``continuum.solve`` with ``integrator = "scipy"``: scipy's BDF with the same
  (exact) Jacobian and the new right-hand side;
* ``numpy``:    ``new`` with the right-hand side run as numpy (``ICIDR_JIT=0``): what the
  compiled right-hand side (:mod:`continuum.jit`, numba) buys on top of CVODE.

Compile time is excluded from the solver times (every model is built, and its kernel
compiled or loaded, before the clock starts) and reported separately: a cold compile into an
empty cache and the load from the disk cache, each in a fresh process.

Goals (issue 9): FD iCIDR Nz = 201 >= 4x faster than the baseline, Chebyshev Nz = 201
>= 3x and under 1 s. CPU time (time.process_time), best of ``--repeat`` interleaved rounds.
Also the right-hand side's cost per call, new vs baseline.

    OMP_NUM_THREADS=1 .venv/bin/python bench/continuum_speed.py [--repeat N] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from baseline import BASELINE, load  # noqa: E402

from continuum import solve  # noqa: E402
from continuum.integrators import resolve  # noqa: E402
from continuum.model import ShearCellModel  # noqa: E402
from icidr.case import load_case  # noqa: E402
from icidr.initial import InitialField  # noqa: E402

RHEOLOGY = {"icidr": ["initial.kind=sine", "continuum.rheology=icidr", "continuum.t_end=20.0"],
            "muI": ["initial.kind=gaussian_w", "continuum.rheology=muI", "continuum.t_end=0.5",
                    "continuum.n_outputs=101"]}
GRIDS = {"FD 201": ["continuum.scheme=fd", "continuum.nz=201"],
         "FD 1601": ["continuum.scheme=fd", "continuum.nz=1601"],
         "Cheb 201": ["continuum.scheme=chebyshev", "continuum.nz=201"]}


def timed(fn):
    t0 = time.process_time()
    sol = fn()
    return time.process_time() - t0, sol


def rhs_cost(case, old_model_cls, calls=3000):
    """CPU microseconds per right-hand-side call, new model vs the baseline's."""
    out = []
    for cls in (ShearCellModel, old_model_cls):
        m = cls.from_case(case)
        y = m.initial_state(InitialField.from_case(case))
        t0 = time.process_time()
        for _ in range(calls):
            m.rhs(0.0, y)
        out.append((time.process_time() - t0) / calls * 1e6)
    return out


def compile_cost():
    """(cold compile s, cached load s) of the FD iCIDR kernels, each in a fresh process."""
    import os
    import subprocess
    import tempfile

    code = ("import time; t = time.perf_counter(); from continuum import jit; "
            "from continuum.model import ShearCellModel; from icidr.case import load_case; "
            "ShearCellModel.from_case(load_case(None, ['continuum.scheme=fd'])); "
            "print(time.perf_counter() - t, sum(jit.compile_seconds.values()))")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "ICIDR_JIT_CACHE": tmp}
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            out.append(float(res.stdout.split()[1]))
    return out


def numpy_model(case):
    import os

    os.environ["ICIDR_JIT"] = "0"
    try:
        return ShearCellModel.from_case(case)
    finally:
        del os.environ["ICIDR_JIT"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="best of N interleaved rounds")
    ap.add_argument("--quick", action="store_true", help="skip FD Nz = 1601")
    ap.add_argument("--cpu", action="store_true", help="accepted for compatibility: the "
                    "clock is always process CPU time")
    args = ap.parse_args()
    old = load()
    from continuum_baseline.model import ShearCellModel as OldModel

    new_name = resolve(load_case().continuum.integrator)
    print(f"CPU time (process_time), best of {args.repeat}; new = continuum.solve with "
          f"integrator '{new_name}'; baseline = solver at {BASELINE}")
    problems = [(g, r) for r in RHEOLOGY for g in GRIDS
                if not (args.quick and g == "FD 1601")]
    best, sols = {}, {}
    for g, r in problems:                   # compile (or load) the kernels off the clock
        ShearCellModel.from_case(load_case(None, RHEOLOGY[r] + GRIDS[g]))
    for rnd in range(args.repeat):
        for g, r in problems:
            case = load_case(None, RHEOLOGY[r] + GRIDS[g])
            for who, fn in (("new", lambda: solve(case)),
                            ("baseline", lambda: old.solve(case)),
                            ("scipy", lambda: solve(case, integrator="scipy")),
                            ("numpy", lambda: solve(case, model=numpy_model(case)))):
                t, sol = timed(fn)
                key = (g, r, who)
                if t < best.get(key, np.inf):
                    best[key], sols[key] = t, sol
        print(f"round {rnd + 1}/{args.repeat} done", flush=True)

    print()
    print(f"{'problem':18s} {'new s':>8s} {'baseline s':>10s} {'scipy s':>8s} {'numpy s':>8s} "
          f"{'base/new':>8s} {'scipy/new':>9s} {'numpy/new':>9s}   steps new/base/scipy   "
          "t_end new/base/scipy")
    for g, r in problems:
        tn, tb, ts, tp = (best[(g, r, w)] for w in ("new", "baseline", "scipy", "numpy"))
        sn, sb, ss = (sols[(g, r, w)] for w in ("new", "baseline", "scipy"))
        steps = "/".join(str(int(s.stats["steps"])) for s in (sn, sb, ss))
        ends = "/".join(f"{s.t_end:.6g}" for s in (sn, sb, ss))
        print(f"{g + ' ' + r:18s} {tn:8.3f} {tb:10.3f} {ts:8.3f} {tp:8.3f} {tb / tn:7.1f}x "
              f"{ts / tn:8.1f}x {tp / tn:8.1f}x   {steps:20s}   {ends}")
    print()
    for g in ("FD 201", "Cheb 201"):
        case = load_case(None, RHEOLOGY["icidr"] + GRIDS[g])
        n, o = rhs_cost(case, OldModel)
        print(f"right-hand side {g} iCIDR: {n:.1f} us per call (baseline {o:.1f} us, "
              f"{o / n:.2f}x)")
    from continuum import jit

    if jit.enabled():
        cold, warm = compile_cost()
        print(f"compiled right-hand side (FD iCIDR, numba): {cold:.1f} s to compile into an "
              f"empty cache, {warm:.2f} s to load from the disk cache (once per process)")
    else:
        print("numba not installed: the right-hand side runs as numpy (pip install "
              "'icidr[jit]')")
    fd, ch = ("FD 201", "icidr"), ("Cheb 201", "icidr")
    print()
    print(f"FD   Nz=201  iCIDR: new {best[fd + ('new',)]:.3f} s, "
          f"{best[fd + ('baseline',)] / best[fd + ('new',)]:.1f}x the baseline (goal >= 4x)")
    print(f"Cheb Nz=201  iCIDR: new {best[ch + ('new',)]:.3f} s, "
          f"{best[ch + ('baseline',)] / best[ch + ('new',)]:.1f}x the baseline (goal >= 3x, "
          "< 1 s)")
    if not args.quick:
        f1 = ("FD 1601", "icidr")
        steps = [sols[k + ("new",)].stats["steps"] for k in (f1, fd)]
        print(f"FD   Nz=1601 iCIDR: new {best[f1 + ('new',)]:.2f} s = "
              f"{best[f1 + ('new',)] / best[fd + ('new',)]:.1f}x Nz=201 "
              f"({steps[0]:.0f} vs {steps[1]:.0f} steps)")


if __name__ == "__main__":
    main()
