"""Grid convergence: run one case at several Nz and measure the observed order.

Every run is compared with the finest one at the case's output times, on the nodes of the
coarser grid, the finer solution sampled by its grid's own ``interpolate``
(:mod:`continuum.grid`: linear for FD, exact on nested grids with Nz - 1 doubling;
barycentric polynomial for Chebyshev). The error of a field is max over (t, z) of
|f_Nz - f_finest|; the observed order between successive grids is
log(e_1/e_2)/log(h_1/h_2) with h = H/(Nz - 1).
"""

from __future__ import annotations

import numpy as np

from continuum.grid import grid_from_case
from continuum.solver import solve

FIELDS = ("phi", "u", "w")


def sample(sol, z, field: str):
    """``sol.<field>`` (nt, nz) evaluated at heights ``z`` (nt, len(z))."""
    data = getattr(sol, field)
    if sol.case is None:                    # a bare solution: linear between its nodes
        return np.array([np.interp(z, sol.z, row) for row in data])
    return grid_from_case(sol.case).interpolate(data, z)


def errors_against(coarse, fine) -> dict[str, float]:
    """max |coarse - fine| over the common output times, on the coarse nodes, per field."""
    nt = min(len(coarse.t), len(fine.t))
    out = {}
    for f in FIELDS:
        a = getattr(coarse, f)[:nt]
        b = sample(fine, coarse.z, f)[:nt]
        out[f] = float(np.max(np.abs(a - b)))
    return out


def converge(case, nz_list, *, progress=None, solver=solve) -> dict:
    """Run ``case`` at each Nz (ascending); errors vs the finest run and observed orders."""
    nz_list = sorted(set(int(n) for n in nz_list))
    if len(nz_list) < 2:
        raise ValueError("converge needs at least two grid sizes")
    sols = {}
    for nz in nz_list:
        if progress:
            progress(nz)
        sols[nz] = solver(case.replace({"continuum.nz": nz}))
    finest = sols[nz_list[-1]]
    H = case.cell.H
    rows = []
    for nz in nz_list[:-1]:
        e = errors_against(sols[nz], finest)
        rows.append({"nz": nz, "h": H / (nz - 1), "status": sols[nz].status, **e,
                     **{f"order_{f}": float("nan") for f in FIELDS}})
    for a, b in zip(rows, rows[1:]):
        for f in FIELDS:
            with np.errstate(divide="ignore", invalid="ignore"):
                b[f"order_{f}"] = float(np.log(a[f] / b[f]) / np.log(a["h"] / b["h"]))
    return {"reference_nz": nz_list[-1], "rows": rows, "solutions": sols}


def format_table(result: dict) -> str:
    lines = [f"errors vs Nz = {result['reference_nz']} (max over t, z)",
             f"{'Nz':>6} {'h':>8} " + " ".join(f"{'e_' + f:>10} {'p_' + f:>6}" for f in FIELDS)]
    for r in result["rows"]:
        cells = [f"{r[f]:10.3e} {r.get('order_' + f, float('nan')):6.2f}" for f in FIELDS]
        lines.append(f"{r['nz']:6d} {r['h']:8.4f} " + " ".join(cells))
    return "\n".join(lines)
