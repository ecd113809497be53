"""``icidr fit``: steady DEM at a list of phi0 -> Table 1, Figure 1, a ``[material]`` block.

For each phi0 of ``compare.fit_phi0`` the case's DEM ensemble is run (or reused) with
``stages=("prepare", "steady")`` in ``out_dir/phi0_<phi0>/``; the ``steady.dump`` frames of
every repeat are coarse-grained and measured as described in :mod:`compare.fit`.

Files written atomically into ``out_dir``: ``table1.md``, ``table1.csv``, ``points.csv``,
``fig1.png``, ``material.toml`` (``include = "material.toml"`` in a case runs the continuum
on the DEM's own rheology), ``report.md``, ``summary.json``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from compare.ensemble import repeat_profiles
from compare.fit import (PAPER_TABLE_1, figure_1, fit_points, points_csv, steady_point,
                         table_1_csv, table_1_markdown)
from icidr.case import CaseError, to_toml
from icidr.provenance import versions, write_text_atomic


def _say(msg, progress):
    if progress:
        print(f"fit: {msg}", file=sys.stderr, flush=True)


def phi0_case(case, phi0: float):
    if phi0 >= case.material.phi_c:
        raise CaseError(f"compare.fit_phi0 contains {phi0!r}: allowed are values below "
                        f"material.phi_c = {case.material.phi_c!r}")
    return case.replace({"cell.phi0": float(phi0)})


def measure(case, out_dir, *, progress=True, workers=None, repeats=None, run=True):
    """Steady points (one per phi0) from the (run or reused) DEM ensembles."""
    from dem import run_ensemble

    out = Path(out_dir)
    d = float(np.mean(case.dem.diameters))
    rho = case.dem.density
    points, timings = [], {"DEM (LAMMPS)": 0.0, "analysis": 0.0}
    for phi0 in case.compare.fit_phi0:
        c = phi0_case(case, phi0)
        sub = out / f"phi0_{phi0:.4f}"
        t0 = time.perf_counter()
        _say(f"phi0 = {phi0:g}: steady DEM in {sub}", progress)
        res = run_ensemble(c, sub,
                           stages=("prepare", "steady"), workers=workers,
                           progress=progress, repeats=repeats)
        timings["DEM (LAMMPS)"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        runs = [repeat_profiles(r.dir, c, "steady") for r in res.repeats if r.ok]
        if not runs:
            _say(f"phi0 = {phi0:g}: no repeat finished; left out of the fit", progress)
            continue
        points.append(steady_point(phi0, runs, n_blocks=case.compare.fit_blocks, d=d,
                                   rho=rho))
        timings["analysis"] += time.perf_counter() - t0
        p = points[-1]
        _say(f"phi0 = {phi0:g}: I = {p.I:.4f} +- {p.sI:.4f}, mu = {p.mu:.4f} +- "
             f"{p.smu:.4f}, phi = {p.phi:.4f} ({p.n_samples} samples)", progress)
    return points, timings


def write_fit(points, out_dir, *, case=None, timings=None) -> dict:
    """Fit and write every output file; return the summary."""
    out = Path(out_dir)
    if len(points) < 3:
        raise RuntimeError(f"only {len(points)} steady point(s): the mu(I) fit needs >= 3")
    fit = fit_points(points)
    write_text_atomic(out / "table1.md", table_1_markdown(fit) + "\n")
    write_text_atomic(out / "table1.csv", table_1_csv(fit))
    write_text_atomic(out / "points.csv", points_csv(points))
    figure_1(fit, out / "fig1.png")
    mat = ("# Fitted by `icidr fit` from steady DEM (Table 1 keys, (2.10), (2.11)).\n"
           "# Use with: include = \"material.toml\" at the top of a case file.\n"
           + to_toml({"material": fit.material()}))
    write_text_atomic(out / "material.toml", mat)
    report = ["# icidr fit: mu(I), Phi(I) from steady DEM (Table 1, Figure 1)", "",
              table_1_markdown(fit), "", "![Figure 1](fig1.png)", "",
              "Steady points (mean +- standard error over repeats x time blocks):", "",
              "```", points_csv(points).strip(), "```", ""]
    if fit.dof_mu <= 0:
        report.insert(2, "**Warning: as many parameters as points: the mu(I) errors are not "
                         "constrained; add phi0 values.**\n")
    if timings:
        report += ["Time: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()), ""]
    write_text_atomic(out / "report.md", "\n".join(report))
    summary = {"params": fit.params, "errors": fit.errors, "paper": PAPER_TABLE_1,
               "chi2_mu": fit.chi2_mu, "dof_mu": fit.dof_mu, "chi2_phi": fit.chi2_phi,
               "dof_phi": fit.dof_phi,
               "points": [{k: v for k, v in p.__dict__.items() if k != "samples"}
                          for p in points],
               "timings_s": timings or {}, "versions": versions(),
               "case": case.to_toml() if case is not None else ""}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1))
    return summary


def run_fit(case, out_dir, *, progress=True, workers=None, repeats=None) -> dict:
    points, timings = measure(case, out_dir, progress=progress, workers=workers,
                              repeats=repeats)
    summary = write_fit(points, out_dir, case=case, timings=timings)
    _say(f"table: {Path(out_dir) / 'table1.md'}", progress)
    return summary
