"""``icidr smoke``: a small DEM run pushed through the whole chain; problems found.

:func:`run_smoke` runs the DEM smoke case (:mod:`dem.smoke`: 250 disks, H = 10, 2 MPI
ranks, sheared for 50 time units with frames in the last 40, then the case's sine field
(5.7) for one time unit), checks dem's own series (:func:`dem.smoke.series_problems`:
finite pressure, shear stress and kinetic energy, mean steady shear stress > 0) and then
:func:`check_chain`.

``check_chain(dem_out_dir, case)`` reads every finished repeat of a DEM ensemble
directory (``repeat_*/steady.dump``, ``transient.dump``) with :mod:`compare`'s reader,
coarse-grains it, runs a tiny iCIDR comparison, and returns the problems found (empty
list: the chain works):

* every frame run.json lists is read and holds all ``dem.n_particles`` atoms, and every
  per-atom stress is finite (:func:`frame_problems`);
* the area coarse-graining conserves the disks' total area exactly, fields are finite, the
  steady pressure is positive and mu in (0, 1);
* the steady mean u profile is linear within noise: the slab u of the steady frames,
  averaged over them, fits a straight line with an F-test p-value above :data:`P_MIN`
  (errors from block means, :func:`steady_profile`) and slope H du/dz within
  :data:`SLOPE_TOL` of 1 (:func:`linearity`);
* the first transient frame carries the [initial] field, in two ways: slab by slab, its
  mean u and w are the field averaged with the same weights over the same particles within
  :data:`FIELD_SE_MAX` standard errors (:func:`first_frame_mismatch`: the replacement
  itself); and the DEM vs continuum error at t = 0 is below 5 % of V0, or 3 x the
  ensemble's standard error if larger (the times and the continuum's initial state);
* the error table is finite at every common time.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from compare.cg.coarse_grain import Profiles, _wrap, bin_fields
from compare.cg.ensemble_profiles import EnsembleProfiles, repeat_frames
from compare.stats.relative_error import relative_errors
from compare.cg.frames import Frame

P_MIN = 1e-3  # p-value below which the profile is not linear within noise
SLOPE_TOL = 0.2  # |H du/dz - 1| allowed for the steady mean u profile
FIELD_SE_MAX = 4.0  # first transient frame vs the [initial] field, in standard errors


def frame_problems(frames: Frame, n_particles: int, times=None, dt: float = 0.0) -> list[str]:
    """Atom count and finite per-atom stress of the frames of one dump.

    ``times``: the frame times run.json lists; the reader must return exactly these (a
    frame missing an atom makes MDAnalysis drop or misread the frames after it).
    """
    problems = []
    t = np.atleast_1d(np.asarray(frames.time, float))
    if frames.n_particles != n_particles:
        problems.append(f"frames hold {frames.n_particles} atoms, expected {n_particles}")
    if times is not None and (len(t) != len(times)
                              or not np.allclose(t, times, atol=0.5 * dt + 1e-9)):
        problems.append(f"{len(t)} frames read, run.json lists {len(times)} (a frame "
                        f"without all {n_particles} atoms?)")
    if frames.stress is None:
        problems.append("no per-atom stress columns")
    else:
        s = np.asarray(frames.stress, float).reshape(len(t), -1)
        for k in np.flatnonzero(~np.isfinite(s).all(axis=1)):
            problems.append(f"frame at t = {t[k]:g}: non-finite per-atom stress")
    return problems


def steady_profile(prof: Profiles, blocks: int = 4):
    """Mean u per slab over the frames, its standard error and the degrees of freedom of that.

    Frames close in time are correlated, so the error comes from the scatter of ``blocks``
    consecutive block means, pooled over the slabs (all slabs have the same noise in a
    homogeneous Lees–Edwards cell): dof = slabs x (blocks - 1).
    """
    per = np.asarray(prof.u, float)
    b = np.array([x.mean(0) for x in np.array_split(per, blocks)])
    var = np.mean(b.var(0, ddof=1))
    se = np.full(len(prof.z), np.sqrt(var / blocks))
    return prof.z, per.mean(0), se, len(prof.z) * (blocks - 1)


def linearity(zc, u, se, dof_se: int) -> tuple[float, float, float]:
    """(chi^2/dof of the weighted line fit, its p-value (F test), fitted slope)."""
    from scipy.stats import f as f_dist

    w = 1.0 / np.maximum(se, 1e-12) ** 2
    A = np.column_stack([np.ones_like(zc), zc])
    coef = np.linalg.solve(A.T @ (A * w[:, None]), A.T @ (w * u))
    dof = max(1, len(zc) - 2)
    chi2 = float(np.sum(w * (u - A @ coef) ** 2) / dof)
    return chi2, float(f_dist.sf(chi2, dof, dof_se)), float(coef[1])


def profile_problems(prof: Profiles, H: float) -> tuple[list[str], dict]:
    """Is the steady mean u profile linear within noise? -> (problems, {chi2, p, slope})."""
    chi2, pval, slope = linearity(*steady_profile(prof))
    stats = {"chi2": chi2, "p": pval, "slope": slope}
    if pval > P_MIN and abs(slope * H - 1) < SLOPE_TOL:
        return [], stats
    return [f"steady mean u profile not linear within noise: chi2/dof = {chi2:.2f} "
            f"(p = {pval:.2g}, needs > {P_MIN}), H du/dz = {slope * H:.3f} "
            f"(1 +- {SLOPE_TOL})"], stats


def first_frame_mismatch(case, frame: Frame, *, bin_height: float | None = None,
                         method: str | None = None) -> dict:
    """Largest |slab mean - slab field| / standard error for u and w in one ``frame``.

    The field is the [initial] field at the particles' (wrapped) heights, coarse-grained
    with the same weights as the velocities; the standard error is the slab's mass-weighted
    velocity spread over the square root of its particle count (mass / mean mass). Slabs of
    ``bin_height`` (default ``compare.bin_height``), ``method`` default
    ``compare.phi_method``.
    """
    from icidr.initial import InitialField

    f = InitialField.from_case(case)
    bh = case.compare.bin_height if bin_height is None else bin_height
    method = method or case.compare.phi_method
    frame = frame.stacked()
    y, _ = _wrap(frame)
    field = replace(frame, y=y, vx=f.u(y), vy=f.w(y), stress=None)
    p, q = (bin_fields(g, bin_height=bh, method=method) for g in (frame, field))
    count = p.rho * (np.asarray(frame.lx, float)[:, None] * p.bin_height) / np.mean(frame.mass)
    worst = {}
    for c, k in (("u", 0), ("w", 1)):
        var = np.maximum(-p.sigma_kinetic[..., k] / p.rho, 0.0)  # mass-weighted spread
        se = np.sqrt(var / np.maximum(count, 1)) + 1e-9
        worst[c] = float(np.max(np.abs(getattr(p, c) - getattr(q, c)) / se))
    return worst


def _finished_repeats(dem_out_dir: Path) -> list[Path]:
    out = []
    for d in sorted(Path(dem_out_dir).glob("repeat_*")):
        try:
            if json.loads((d / "run.json").read_text()).get("status") == "finished":
                out.append(d)
        except (OSError, json.JSONDecodeError):
            continue
    return out


def check_chain(dem_out_dir, case, *, nz: int = 21, summary: dict | None = None) -> list[str]:
    """Coarse-grain the smoke run's frames and compare with a tiny iCIDR run; -> problems.

    ``summary``, if given, receives per repeat the steady linearity figures
    (``{"repeat_000": {"chi2": .., "p": .., "slope": ..}}``).
    """
    problems: list[str] = []
    reps = _finished_repeats(Path(dem_out_dir))
    if not reps:
        return [f"{dem_out_dir}: no finished repeat to coarse-grain"]
    transient = []
    for rdir in reps:
        listed = json.loads((rdir / "run.json").read_text()).get("dumps", {})
        for stage in ("steady", "transient"):
            if not (rdir / f"{stage}.dump").exists():
                continue
            found, frames, prof = _read_stage(rdir, stage, case, listed)
            problems += found
            if prof is None:
                continue
            where = f"{rdir.name}/{stage}"
            if stage == "steady":
                found, stats = _steady_problems(prof, case.cell.H)
                if summary is not None:
                    summary[rdir.name] = stats
            else:
                found = _first_frame_problems(case, frames)
                transient.append(prof)
            problems += [f"{where}: {p}" for p in found]
    if not transient:
        return problems + ["no transient.dump to compare with iCIDR"]
    try:
        ens = EnsembleProfiles.from_profiles(transient)
    except ValueError as e:
        return problems + [f"ensemble of transient profiles: {e}"]
    return problems + _icidr_problems(ens, case, nz)


def _read_stage(rdir: Path, stage: str, case, listed: dict):
    """Read and coarse-grain one stage's dump: (problems, frames, profiles or None).

    Frames complete and finite (:func:`frame_problems`), fields finite, the disks' area
    conserved between frames (area coarse-graining)."""
    where = f"{rdir.name}/{stage}"
    try:
        frames = repeat_frames(rdir, stage)
        prof = bin_fields(frames, bin_height=case.compare.bin_height,
                          method=case.compare.phi_method)
    except Exception as e:  # a reader failure is a problem, not a crash
        return [f"{where}.dump: coarse-graining failed: {e}"], None, None
    times = [t for _, t in listed[stage]] if stage in listed else None
    problems = [f"{where}: {p}" for p in
                frame_problems(frames, case.dem.n_particles, times, case.dem.dt)]
    for name in ("phi", "u", "w", "p", "mu"):
        if not np.isfinite(prof.field(name)).all():
            problems.append(f"{where}: non-finite {name}")
    area = prof.phi.mean(axis=1) * case.cell.H  # x L gives the disks' area per frame
    if np.ptp(area) > 1e-9 * area.mean():
        problems.append(f"{where}: disk area not conserved between "
                        f"frames ({area.min():.12g} .. {area.max():.12g})")
    return problems, frames, prof


def _steady_problems(prof: Profiles, H: float) -> tuple[list[str], dict]:
    """Steady stage: p > 0, mu in (0, 1), the mean u profile linear with slope V0/H within
    :data:`SLOPE_TOL` (:func:`profile_problems`) -> (problems, linearity figures)."""
    problems = []
    p = prof.p.mean()
    mu = np.nanmean(prof.tau_norm.mean(axis=0)) / p if p > 0 else float("nan")
    if not p > 0:
        problems.append(f"mean pressure {p:.3g} not > 0")
    elif not 0 < mu < 1:
        problems.append(f"mu = {mu:.3g} outside (0, 1)")
    lin, stats = profile_problems(prof, H)
    return problems + lin, stats


def _first_frame_problems(case, frames: Frame) -> list[str]:
    """Transient stage: the first frame carries the [initial] field
    (:func:`first_frame_mismatch`)."""
    worst = first_frame_mismatch(case, frames[0])
    if max(worst.values()) > FIELD_SE_MAX:
        return [f"first frame does not carry the [initial] field: worst slab off by {worst} "
                "standard errors"]
    return []


def _icidr_problems(ens: EnsembleProfiles, case, nz: int) -> list[str]:
    """A tiny iCIDR run against the ensemble: every DEM time reached, finite errors, and
    at t = 0 (both carry the [initial] field) a difference within the DEM's noise."""
    from continuum import solve

    problems = []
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
        noise = {n: float(np.nanmax(ens.std[n][0]) / np.sqrt(ens.n)) if ens.n > 1 else 0.0
                 for n in ("u", "w")}
        for n in ("u", "w"):
            if tab.max_err[n][0] > max(3 * noise[n], 0.05):
                problems.append(f"t = 0: DEM {n} differs from the [initial] field by "
                                f"{100 * tab.max_err[n][0]:.1f} % (noise {100 * noise[n]:.1f} %)")
    return problems


def run_smoke(out: str | Path | None = None, overrides=()) -> int:
    """``icidr smoke``: 0 if the DEM smoke run and the whole chain pass, else 1."""
    from dem.smoke import run_smoke_ensemble, series_problems
    from dem.outputs import read_series_csv

    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="icidr_smoke_") as tmp:
        out_dir = Path(out) if out else Path(tmp)
        case, r = run_smoke_ensemble(out_dir, overrides)
        if not r.ok:
            print(f"icidr smoke: FAILED: repeat failed: {r.error}", file=sys.stderr)
            return 3  # icidr.errors.FAILED
        problems = series_problems(r.dir)
        lin: dict = {}
        problems += check_chain(out_dir, case, summary=lin)
        ser = read_series_csv(r.dir / "series.csv")
        st = ser["stage"] == "steady"
        s = lin.get(r.dir.name, {"slope": float("nan"), "p": float("nan")})
        print(f"icidr smoke: N = {case.dem.n_particles}, {case.dem.ranks} MPI ranks, "
              f"{time.time() - t0:.1f} s: steady mu = {np.mean(ser['mu'][st]):.3f}, "
              f"I = {np.mean(ser['I'][st]):.3f}, mean u profile: H du/dz = "
              f"{s['slope'] * case.cell.H:.3f}, linear-fit p = {s['p']:.2g}")
    if problems:
        for p in problems:
            print(f"icidr smoke: FAILED: {p}", file=sys.stderr)
        return 3  # icidr.errors.FAILED
    print("icidr smoke: passed")
    return 0
