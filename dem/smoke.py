"""``icidr smoke``: a small DEM run on 2 MPI ranks that fails loudly if anything is off.

A 250-disk cell (H = 10) is prepared, sheared for 50 time units (frames in the last 40) and given the case's sine
field (5.7) for one time unit. Non-zero exit if

* a repeat failed (LAMMPS stops on a lost atom: ``thermo_modify lost error``) or a frame
  does not hold all N atoms;
* any per-atom stress or series value is not finite, or the mean shear stress is not > 0;
* the steady mean u profile is not linear within noise: centre-binned mean u over the
  steady frames must fit a straight line with an F-test p-value above :data:`P_MIN`
  (errors from block means, see :func:`steady_profile`) and slope H du/dz within 20 % of 1;
* the first transient frame does not carry the [initial] field (binned mean u, w of that
  frame vs the field averaged over the same particles, within 4 standard errors).

The centre binning here is deliberately the simplest (numpy histogram of centres); the
coarse-graining of the comparison is ``compare/``'s.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from icidr.case import load_case, packaged_case
from icidr.initial import InitialField
from dem import outputs
from dem.lees_edwards import wrap_y

P_MIN = 1e-3  # p-value below which the profile is not linear within noise
SLOPE_TOL = 0.2

SMOKE_OVERRIDES = {
    "dem.n_particles": 250, "cell.H": 10.0, "dem.steady_time": 50.0,
    "dem.steady_window": 40.0, "dem.steady_dump_interval": 0.5, "dem.prepare_time": 3.0,
    "continuum.t_end": 1.0, "continuum.output_times": [0.0, 0.5, 1.0],
    "dem.repeats": 1, "dem.ranks": 2,
}


def smoke_case(overrides=()):
    case = load_case(packaged_case("fig8_validate"), SMOKE_OVERRIDES)
    return case.replace(dict(overrides)) if overrides else case


def le_wrapped(frame: outputs.DumpFrame, H: float) -> outputs.DumpFrame:
    """The frame with every y in [0, H) and the Lees–Edwards shift applied to vx.

    LAMMPS remaps atoms into the box only when it rebuilds neighbour lists, so a dump can
    hold an atom just outside [0, H) (about 5 in 10^5 atom-frames at N = 900).
    """
    y, vx = wrap_y(frame["y"], frame["vx"], H)
    return outputs.DumpFrame(frame.step, frame.box, {**frame.columns, "y": y, "vx": vx})


def binned_means(frame: outputs.DumpFrame, H: float, bin_height: float, values: dict):
    """Mass-weighted means of per-atom ``values`` in bins of the centre height y."""
    nb = max(1, int(round(H / bin_height)))
    edges = np.linspace(0.0, H, nb + 1)
    y = np.mod(frame["y"], H)
    m = frame["mass"]
    mass, _ = np.histogram(y, edges, weights=m)
    count, _ = np.histogram(y, edges)
    out = {k: np.histogram(y, edges, weights=m * v)[0] / mass for k, v in values.items()}
    return 0.5 * (edges[1:] + edges[:-1]), out, count


def steady_profile(frames, H: float, bin_height: float = 2.0, blocks: int = 4):
    """Mean u per bin over frames, its standard error and the degrees of freedom of that.

    Frames close in time are correlated, so the error comes from the scatter of ``blocks``
    consecutive block means, pooled over the bins (all bins have the same noise in a
    homogeneous Lees–Edwards cell): dof = bins x (blocks - 1).
    """
    per = []
    for f in frames:
        f = le_wrapped(f, H)
        zc, m, _ = binned_means(f, H, bin_height, {"u": f["vx"]})
        per.append(m["u"])
    per = np.array(per)
    b = np.array([x.mean(0) for x in np.array_split(per, blocks)])
    var = np.mean(b.var(0, ddof=1))
    se = np.full(len(zc), np.sqrt(var / blocks))
    return zc, per.mean(0), se, len(zc) * (blocks - 1)


def linearity(zc, u, se, dof_se: int) -> tuple[float, float, float]:
    """(chi^2/dof of the weighted line fit, its p-value (F test), fitted slope)."""
    from scipy.stats import f as f_dist

    w = 1.0 / np.maximum(se, 1e-12) ** 2
    A = np.column_stack([np.ones_like(zc), zc])
    coef = np.linalg.solve(A.T @ (A * w[:, None]), A.T @ (w * u))
    dof = max(1, len(zc) - 2)
    chi2 = float(np.sum(w * (u - A @ coef) ** 2) / dof)
    return chi2, float(f_dist.sf(chi2, dof, dof_se)), float(coef[1])


def first_frame_mismatch(case, frame: outputs.DumpFrame, bin_height: float = 2.0):
    """Largest |binned mean - binned field| / standard error for u and w in ``frame``."""
    H = case.cell.H
    f = InitialField.from_case(case)
    frame = le_wrapped(frame, H)
    y = frame["y"]
    zc, m, count = binned_means(frame, H, bin_height,
                                {"u": frame["vx"], "w": frame["vy"],
                                 "fu": f.u(y), "fw": f.w(y),
                                 "u2": frame["vx"] ** 2, "w2": frame["vy"] ** 2})
    worst = {}
    for c, fc, c2 in (("u", "fu", "u2"), ("w", "fw", "w2")):
        var = np.maximum(m[c2] - m[c] ** 2, 0.0)
        se = np.sqrt(var / np.maximum(count, 1)) + 1e-9
        worst[c] = float(np.max(np.abs(m[c] - m[fc]) / se))
    return worst


def check_repeat(case, rdir: Path) -> list[str]:
    """Problems found in one finished repeat directory (empty list: all good)."""
    problems = []
    H, n = case.cell.H, case.dem.n_particles
    steady_frames = outputs.read_dump(rdir / "steady.dump")
    frames = steady_frames
    if (rdir / "transient.dump").exists():
        frames = frames + outputs.read_dump(rdir / "transient.dump")
    for f in frames:
        if f.n_atoms != n:
            problems.append(f"frame at step {f.step}: {f.n_atoms} atoms, expected {n}")
        s = np.column_stack([f["c_stress[1]"], f["c_stress[2]"], f["c_stress[4]"]])
        if not np.isfinite(s).all():
            problems.append(f"frame at step {f.step}: non-finite per-atom stress")
    ser = outputs.read_series_csv(rdir / "series.csv")
    for k in ("pressure", "shear_stress", "kinetic_energy"):
        if not np.isfinite(ser[k]).all():
            problems.append(f"series.csv: non-finite {k}")
    st = ser["stage"] == "steady"
    tau = float(np.mean(ser["shear_stress"][st]))
    if not tau > 0:
        problems.append(f"mean steady shear stress {tau:.3g} is not > 0")
    zc, u, se, dof = steady_profile(steady_frames, H)
    chi2, pval, slope = linearity(zc, u, se, dof)
    if not (pval > P_MIN and abs(slope * H - 1) < SLOPE_TOL):
        problems.append(f"steady mean u profile not linear within noise: chi2/dof = {chi2:.2f} "
                        f"(p = {pval:.2g}, needs > {P_MIN}), H du/dz = {slope * H:.3f} "
                        f"(1 +- {SLOPE_TOL})")
    if (rdir / "transient.dump").exists():
        worst = first_frame_mismatch(case, outputs.read_dump(rdir / "transient.dump")[0])
        if max(worst.values()) > 4:
            problems.append(f"first transient frame does not carry the [initial] field: "
                            f"worst bin off by {worst} standard errors")
    return problems


def run_smoke(out: str | Path | None = None, overrides=()) -> int:
    from dem.ensemble import run_ensemble

    case = smoke_case(overrides)
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="icidr_smoke_") as tmp:
        out_dir = Path(out) if out else Path(tmp)
        res = run_ensemble(case, out_dir, progress=False)
        r = res.repeats[0]
        if not r.ok:
            print(f"icidr smoke: FAILED: repeat failed: {r.error}", file=sys.stderr)
            return 1
        problems = check_repeat(case, r.dir)
        ser = outputs.read_series_csv(r.dir / "series.csv")
        st = ser["stage"] == "steady"
        chi2, pval, slope = linearity(*steady_profile(outputs.read_dump(r.dir / "steady.dump"),
                                                      case.cell.H))
        print(f"icidr smoke: N = {case.dem.n_particles}, {case.dem.ranks} MPI ranks, "
              f"{time.time() - t0:.1f} s: steady mu = {np.mean(ser['mu'][st]):.3f}, "
              f"I = {np.mean(ser['I'][st]):.3f}, mean u profile: H du/dz = "
              f"{slope * case.cell.H:.3f}, linear-fit p = {pval:.2g}")
    if problems:
        for p in problems:
            print(f"icidr smoke: FAILED: {p}", file=sys.stderr)
        return 1
    print("icidr smoke: passed")
    return 0
