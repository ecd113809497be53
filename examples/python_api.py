"""The Python API in one script: load a case, solve the continuum, run a small DEM ensemble,
coarse-grain it and compare (public names only; see docs/python-api.md).

    python examples/python_api.py OUT_DIR

A 100-disk cell, 2 repeats, about 10 s on 2 cores. Prints the largest relative error.
"""

import sys
from pathlib import Path

from icidr import load_case, packaged_case
from continuum import solve
from dem import run_ensemble
from compare import checked_ensemble, compare_to

out = Path(sys.argv[1] if len(sys.argv) > 1 else "api_example")

# the Figure 8 case, made small: every key not given keeps the paper's value
case = load_case(packaged_case("fig8_validate"), {
    "dem.n_particles": 100, "cell.H": 6.0, "dem.repeats": 2, "dem.ranks": 1,
    "dem.steady_time": 3.0, "dem.steady_window": 2.0, "dem.prepare_time": 1.0,
    "continuum.t_end": 2.0, "continuum.output_times": [0.0, 0.5, 1.0, 1.5, 2.0],
    "continuum.nz": 41})

sol = solve(case)                                      # iCIDR, (5.3)-(5.6)
print(f"continuum: {sol.status} to t = {sol.t_end:g}, {len(sol.t)} output times")

res = run_ensemble(case, out / "dem", progress=False)  # LAMMPS, resumable
print(f"DEM: {sum(r.ok for r in res.repeats)}/{len(res.repeats)} repeats finished")

dem = checked_ensemble(case, res.repeats)              # coarse-grained, damaged ones left out
ens = dem.ensemble                                     # mean and std over repeats
print(f"coarse-grained: {ens.n} repeats, {len(ens.t)} times, {len(ens.z)} bins")

table = compare_to(ens, sol, case)                     # the error metric of Figure 8
worst, field, t = table.worst
print(f"largest relative error {100 * worst:.2f} % ({field} at t = {t:g}); paper: < 2.5 %")
