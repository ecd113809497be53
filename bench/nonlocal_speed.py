"""Cost of a non-local solve of Figure 8 (FD, Nz = 201) against iCIDR's, same run (issue 20).

    .venv/bin/python bench/nonlocal_speed.py [--repeats 3]

Prints the wall time (best of ``--repeats``) of ``continuum.solve`` on fig8_validate at
Nz = 201 for iCIDR, the fluidity model and the fluctuation-energy model, each with the
case's integrator (CVODE: the band LU in the node-major order, the compiled right-hand side
when numba is installed) and with scipy's BDF (``continuum.integrator = "scipy"``: sparse
LU; the non-local models' complex-step Jacobian and numpy right-hand side), and their
ratios to iCIDR's with the case's integrator. The target of issue 20 is a ratio <= 3.
"""

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from continuum.solver import solve  # noqa: E402
from icidr.case import load_case, packaged_case  # noqa: E402


def best(case, n):
    solve(case)                     # warm: compile or load the numba cache
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        sol = solve(case)
        out.append(time.perf_counter() - t0)
    return min(out), sol


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    base = load_case(packaged_case("fig8_validate")).replace({"continuum.nz": 201})
    scipy = {"continuum.integrator": "scipy"}
    fluidity = base.replace({"continuum.rheology": "fluidity", "material.fluidity_A": 0.69})
    temperature = base.replace({"continuum.rheology": "temperature"})
    runs = {"icidr (case integrator)": base,
            "icidr (scipy)": base.replace(scipy),
            "fluidity (A = 0.69, T0 = 0.01)": fluidity,
            "fluidity (scipy)": fluidity.replace(scipy),
            "temperature (K = 0, lambda = 1)": temperature,
            "temperature (scipy)": temperature.replace(scipy)}
    times = {}
    for lab, c in runs.items():
        t, sol = best(c, a.repeats)
        times[lab] = t
        print(f"{lab:34s} {t:7.2f} s  ({sol.integrator}, {sol.stats.get('steps')} steps, "
              f"{sol.status})", flush=True)
    ref = times["icidr (case integrator)"]
    for lab, t in times.items():
        print(f"{lab:34s} ratio to iCIDR {t / ref:6.2f}")


if __name__ == "__main__":
    main()
