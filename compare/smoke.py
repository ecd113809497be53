"""The comparison half of ``icidr smoke``: push a small DEM run through the whole chain.

``check_chain(dem_out_dir, case)`` coarse-grains every finished repeat of a DEM ensemble
directory (``repeat_*/steady.dump``, ``transient.dump``) with :mod:`compare`, runs a tiny
iCIDR comparison, and returns the problems found (empty list: the chain works). It checks
identities that must hold whatever the physics: the area coarse-graining conserves the
disks' total area exactly, fields are finite, the steady pressure is positive and mu in
(0, 1), the steady shear rate is V0/H within 30 %, the first transient frame carries the
[initial] field (DEM vs continuum error at t = 0 below 5 % of V0, or 3 x the ensemble's
standard error if larger), and the error
table is finite at every common time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from compare.coarse_grain import shear_rate
from compare.ensemble import EnsembleProfiles, repeat_profiles
from compare.errors import relative_errors


def _finished_repeats(dem_out_dir: Path) -> list[Path]:
    out = []
    for d in sorted(Path(dem_out_dir).glob("repeat_*")):
        try:
            if json.loads((d / "run.json").read_text()).get("status") == "finished":
                out.append(d)
        except (OSError, json.JSONDecodeError):
            continue
    return out


def check_chain(dem_out_dir, case, *, nz: int = 21) -> list[str]:
    """Coarse-grain the smoke run's frames and compare with a tiny iCIDR run; -> problems."""
    problems: list[str] = []
    reps = _finished_repeats(Path(dem_out_dir))
    if not reps:
        return [f"{dem_out_dir}: no finished repeat to coarse-grain"]
    H = case.cell.H
    transient = []
    for rdir in reps:
        for stage in ("steady", "transient"):
            if not (rdir / f"{stage}.dump").exists():
                continue
            try:
                prof = repeat_profiles(rdir, case, stage)
            except Exception as e:  # a reader failure is a problem, not a crash
                problems.append(f"{rdir.name}/{stage}.dump: coarse-graining failed: {e}")
                continue
            for name in ("phi", "u", "w", "p", "mu"):
                if not np.isfinite(prof.field(name)).all():
                    problems.append(f"{rdir.name}/{stage}: non-finite {name}")
            area = prof.phi.mean(axis=1) * H  # x L gives the disks' area per frame
            if np.ptp(area) > 1e-9 * area.mean():
                problems.append(f"{rdir.name}/{stage}: disk area not conserved between "
                                f"frames ({area.min():.12g} .. {area.max():.12g})")
            if stage == "steady":
                p = prof.p.mean()
                mu = np.nanmean(prof.tau_norm.mean(axis=0)) / p if p > 0 else float("nan")
                if not p > 0:
                    problems.append(f"{rdir.name}/steady: mean pressure {p:.3g} not > 0")
                elif not 0 < mu < 1:
                    problems.append(f"{rdir.name}/steady: mu = {mu:.3g} outside (0, 1)")
                g = float(np.mean(shear_rate(prof)))
                if abs(g * H - 1) > 0.3:
                    problems.append(f"{rdir.name}/steady: measured shear rate x H = "
                                    f"{g * H:.3f}, expected 1 +- 0.3")
            else:
                transient.append(prof)
    if not transient:
        return problems + ["no transient.dump to compare with iCIDR"]
    try:
        ens = EnsembleProfiles.from_profiles(transient)
    except ValueError as e:
        return problems + [f"ensemble of transient profiles: {e}"]
    from continuum import solve

    sol = solve(case.replace({"continuum.nz": nz}))
    tab = relative_errors(ens.z, ens.t, ens.mean, sol.z, sol.t,
                          {"phi": sol.phi, "u": sol.u, "w": sol.w},
                          bin_height=ens.bin_height, phi0=case.cell.phi0,
                          time_tol=0.5 * case.dem.dt + 1e-9)
    if tab.missing_times:
        problems.append(f"iCIDR nz = {nz} did not reach DEM times {tab.missing_times} "
                        f"(status {sol.status})")
    for name, e in tab.max_err.items():
        if not np.isfinite(e).all():
            problems.append(f"error table: non-finite {name} errors")
    if len(tab.t) and tab.t[0] == 0.0:
        # at t = 0 both carry the [initial] field: the error is the DEM's noise only
        noise = {n: float(np.nanmax(ens.std[n][0]) / np.sqrt(ens.n)) if ens.n > 1 else 0.0
                 for n in ("u", "w")}
        for n in ("u", "w"):
            if tab.max_err[n][0] > max(3 * noise[n], 0.05):
                problems.append(f"t = 0: DEM {n} differs from the [initial] field by "
                                f"{100 * tab.max_err[n][0]:.1f} % (noise {100 * noise[n]:.1f} %)")
    return problems
