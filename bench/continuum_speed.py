"""Speed of the continuum solver (issue 2): prints times and ratios measured in ONE run.

iCIDR, IC (5.7), t in [0, 20]:
  1. FD Nz = 201 with the exact sparse Jacobian vs scipy BDF with no Jacobian information
     (dense finite-difference Jacobian) -- goal >= 20x;
  2. FD Nz = 1601 vs FD Nz = 201 (exact Jacobian)              -- goal <= 10x;
  3. Chebyshev Nz = 201 (exact dense Jacobian)                   -- goal < 3 s.
Also: FD Nz = 201 with a finite-difference Jacobian on the known sparsity pattern, and the
Nz = 1601 / 201 ratio for the smooth IC (3.16).

    OMP_NUM_THREADS=1 .venv/bin/python bench/continuum_speed.py [--repeat N] [--cpu]
"""

from __future__ import annotations

import argparse
import time

from continuum import solve
from icidr.case import load_case


CLOCK = time.perf_counter


def timed(overrides, jacobian="exact", repeat=1, kind="sine"):
    case = load_case(None, [f"initial.kind={kind}", "continuum.rheology=icidr",
                            "continuum.t_end=20.0", *overrides])
    best, sol = float("inf"), None
    for _ in range(repeat):
        t0 = CLOCK()
        sol = solve(case, jacobian=jacobian)
        best = min(best, CLOCK() - t0)
    assert sol.status == "finished", sol.message
    return best, sol


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="best of N for the fast runs")
    ap.add_argument("--cpu", action="store_true", help="time by process CPU time (steadier "
                    "than wall time on a shared machine)")
    args = ap.parse_args()
    global CLOCK
    CLOCK = time.process_time if args.cpu else time.perf_counter
    print(f"clock: {'process CPU time' if args.cpu else 'wall time'}")
    fast = {"fd201": ["continuum.scheme=fd", "continuum.nz=201"],
            "fd1601": ["continuum.scheme=fd", "continuum.nz=1601"],
            "cheb201": ["continuum.scheme=chebyshev", "continuum.nz=201"]}
    best, sols = {k: float("inf") for k in fast}, {}
    base = sparse = float("inf")
    for rnd in range(args.repeat):   # interleaved rounds, best of each: robust to load swings
        for k, ov in fast.items():
            t, sols[k] = timed(ov)
            best[k] = min(best[k], t)
        sparse = min(sparse, timed(fast["fd201"], "sparsity")[0])
        for k in ("fd201", "fd1601"):   # smooth IC (3.16): cost vs Nz without the front
            t, sols[k + "_g"] = timed(fast[k], kind="gaussian_w")
            best[k + "_g"] = min(best.get(k + "_g", float("inf")), t)
        if rnd == 0:
            base, sols["base"] = timed(fast["fd201"], "none")
        print(f"round {rnd + 1}/{args.repeat} done", flush=True)
    fd201, fd1601, cheb = best["fd201"], best["fd1601"], best["cheb201"]
    for k, label in (("fd201", "FD   Nz=201  exact Jacobian  "),
                     ("fd1601", "FD   Nz=1601 exact Jacobian  "),
                     ("cheb201", "Cheb Nz=201  exact Jacobian  ")):
        st = sols[k].stats
        print(f"{label}{best[k]:8.3f} s  ({st['steps']} steps, {st['jac_calls']} Jacobians, "
              f"{st['lu_calls']} LUs)")
    print(f"FD   Nz=201  sparsity pattern  {sparse:8.3f} s")
    print(f"FD   Nz=201  no Jacobian info  {base:8.3f} s  ({sols['base'].stats['steps']} steps)")
    print()
    print(f"speed-up vs no Jacobian info (goal >= 20): {base / fd201:8.1f}x")
    print(f"speed-up vs sparsity-pattern FD Jacobian:  {sparse / fd201:8.1f}x")
    print(f"Nz 1601 / Nz 201 time (goal <= 10):       {fd1601 / fd201:8.1f}x  (steps "
          f"{sols['fd1601'].stats['steps'] / sols['fd201'].stats['steps']:.1f}x: the edge of "
          "the dilating core sharpens with Nz)")
    print(f"  same for the smooth IC (3.16):           "
          f"{best['fd1601_g'] / best['fd201_g']:8.1f}x  (steps "
          f"{sols['fd1601_g'].stats['steps'] / sols['fd201_g'].stats['steps']:.1f}x)")
    print(f"Chebyshev Nz=201 (goal < 3 s):             {cheb:8.2f} s  "
          f"({cheb / fd201:.1f}x FD Nz=201)")


if __name__ == "__main__":
    main()
