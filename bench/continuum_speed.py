"""Speed of the continuum solver (issue 2): prints times and ratios measured in ONE run.

iCIDR, IC (5.7), t in [0, 20]:
  1. FD Nz = 201 with the exact sparse Jacobian vs scipy BDF with no Jacobian information
     (dense finite-difference Jacobian) -- goal >= 20x;
  2. FD Nz = 1601 vs FD Nz = 201 (exact Jacobian)              -- goal <= 10x;
  3. Chebyshev Nz = 201 (exact dense Jacobian)                   -- goal < 3 s.
Also: FD Nz = 201 with a finite-difference Jacobian on the known sparsity pattern.

    OMP_NUM_THREADS=1 .venv/bin/python bench/continuum_speed.py [--repeat N] [--cpu]
"""

from __future__ import annotations

import argparse
import time

from continuum import solve
from icidr.case import load_case


CLOCK = time.perf_counter


def timed(overrides, jacobian="exact", repeat=1):
    case = load_case(None, ["initial.kind=sine", "continuum.rheology=icidr",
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
    r = args.repeat
    fd201, s = timed(["continuum.scheme=fd", "continuum.nz=201"], repeat=r)
    print(f"FD   Nz=201  exact Jacobian    {fd201:8.3f} s  ({s.stats['steps']} steps, "
          f"{s.stats['jac_calls']} Jacobians, {s.stats['lu_calls']} LUs)", flush=True)
    sparse, _ = timed(["continuum.scheme=fd", "continuum.nz=201"], "sparsity", repeat=r)
    print(f"FD   Nz=201  sparsity pattern  {sparse:8.3f} s", flush=True)
    base, s = timed(["continuum.scheme=fd", "continuum.nz=201"], "none")
    print(f"FD   Nz=201  no Jacobian info  {base:8.3f} s  ({s.stats['steps']} steps)",
          flush=True)
    fd1601, s = timed(["continuum.scheme=fd", "continuum.nz=1601"], repeat=r)
    print(f"FD   Nz=1601 exact Jacobian    {fd1601:8.3f} s  ({s.stats['steps']} steps)",
          flush=True)
    cheb, s = timed(["continuum.scheme=chebyshev", "continuum.nz=201"], repeat=r)
    print(f"Cheb Nz=201  exact Jacobian    {cheb:8.3f} s  ({s.stats['steps']} steps, "
          f"{s.stats['jac_calls']} Jacobians, {s.stats['lu_calls']} LUs)", flush=True)
    print()
    print(f"speed-up vs no Jacobian info (goal >= 20): {base / fd201:8.1f}x")
    print(f"speed-up vs sparsity-pattern FD Jacobian:  {sparse / fd201:8.1f}x")
    print(f"Nz 1601 / Nz 201 time (goal <= 10):       {fd1601 / fd201:8.1f}x")
    print(f"Chebyshev Nz=201 (goal < 3 s):             {cheb:8.2f} s  "
          f"({cheb / fd201:.1f}x FD Nz=201)")


if __name__ == "__main__":
    main()
