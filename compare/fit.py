"""Fit of mu(I) (2.10) and Phi(I) (2.11) to steady DEM: Table 1 and Figure 1.

Measurement (app. C). For each steady run (one phi0), every frame of ``steady.dump`` is
coarse-grained into slabs; the frames of each repeat are cut into ``n_blocks`` consecutive
time blocks. Per block: the stress tensor and phi are averaged over frames and slabs (they
are uniform in z at steady state, app. C), the shear rate is the least-squares slope of the
slab velocities u(z), and

    p = -(sxx + szz)/2,  ||tau|| = sqrt(((sxx - szz)/2)^2 + sxz^2)   (2.3), ERRATA 1,
    mu = ||tau||/p,      I = gamma_dot d / sqrt(p/rho_*)            (2.9) with w_z = 0,

with d the mean diameter and rho_* the grain density of the case. The point of a run is the
mean over all (repeat, block) samples; its uncertainty is the larger of the standard error
over all blocks (std/sqrt(n), valid when a block is longer than the stress correlation
time) and the standard error of the repeat means (independent runs, always valid).

Fits (scipy.optimize.curve_fit, ``absolute_sigma=True``, so the covariance is that of the
stated errors):

* (2.10) ``mu = mu_s + (mu_d - mu_s)/(I0/I + 1)`` against I, with the effective variance
  ``sigma_mu^2 + (dmu/dI sigma_I)^2`` (errors in I propagated; iterated to convergence);
* (2.11) ``phi = phi_c - a I``, fitted as ``I = (phi_c - phi)/a`` because phi0 is the control
  variable of each run (exact) and I the measured one; sigma_I plus ``sigma_phi/a``.

With 5 parameters and 5 runs (the paper's 0.76-0.80) the mu(I) fit has 2 degrees of
freedom: use several phi0 (``--phi0``) and repeats for meaningful uncertainties.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import curve_fit

from compare.coarse_grain import Profiles, shear_rate

PAPER_TABLE_1 = {"mu_s": 0.248, "mu_d": 0.588, "I0": 0.145, "phi_c": 0.817, "a": 0.314}


def mu_of_I(I, mu_s, mu_d, I0):
    """(2.10): mu(I) = mu_s + (mu_d - mu_s)/(I0/I + 1)."""
    I = np.asarray(I, float)
    return mu_s + (mu_d - mu_s) / (I0 / I + 1.0)


def phi_of_I(I, phi_c, a):
    """(2.11): Phi(I) = phi_c - a I."""
    return phi_c - a * np.asarray(I, float)


@dataclass
class SteadyPoint:
    """One steady run: means and standard errors over (repeat, block) samples."""

    phi0: float
    I: float
    mu: float
    phi: float
    p: float
    gamma_dot: float
    sI: float
    smu: float
    sphi: float
    n_samples: int
    samples: dict = field(default_factory=dict, repr=False)


def block_samples(profiles: Profiles, n_blocks: int, *, d: float, rho: float) -> dict:
    """Per time block of one repeat: I, mu, phi, p, gamma_dot (arrays of n_blocks)."""
    nf = len(profiles.t)
    n_blocks = max(1, min(n_blocks, nf))
    out = {k: [] for k in ("I", "mu", "phi", "p", "gamma_dot")}
    gd = shear_rate(profiles)
    for idx in np.array_split(np.arange(nf), n_blocks):
        s = profiles.sigma[idx].mean(axis=(0, 1))  # (sxx, szz, sxz) over frames and slabs
        p = -0.5 * (s[0] + s[1])
        tau = np.hypot(0.5 * (s[0] - s[1]), s[2])
        g = float(np.mean(gd[idx]))
        out["p"].append(p)
        out["mu"].append(tau / p)
        out["gamma_dot"].append(g)
        out["I"].append(abs(g) * d / np.sqrt(p / rho))
        out["phi"].append(float(np.mean(profiles.phi[idx])))
    return {k: np.array(v) for k, v in out.items()}


def steady_point(phi0: float, repeats: list[Profiles], *, n_blocks: int, d: float,
                 rho: float) -> SteadyPoint:
    """Combine the blocks of all repeats of one steady run into a point with errors."""
    parts = [block_samples(p, n_blocks, d=d, rho=rho) for p in repeats]
    s = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    n = len(s["I"])

    def se(x, key):
        """max(SE over all blocks, SE of the repeat means): blocks of one repeat may be
        correlated (then the repeat scatter is the honest one)."""
        blocks = float(np.std(x, ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
        if len(parts) < 2:
            return blocks
        means = np.array([q[key].mean() for q in parts])
        reps = float(np.std(means, ddof=1) / np.sqrt(len(means)))
        return max(blocks, reps) if np.isfinite(blocks) else reps

    return SteadyPoint(phi0, float(s["I"].mean()), float(s["mu"].mean()),
                       float(s["phi"].mean()), float(s["p"].mean()),
                       float(s["gamma_dot"].mean()), se(s["I"], "I"), se(s["mu"], "mu"),
                       se(s["phi"], "phi"),
                       n, s)


@dataclass
class FitResult:
    """Fitted parameters, their standard errors and covariances, and the data used."""

    params: dict
    errors: dict
    cov_mu: np.ndarray
    cov_phi: np.ndarray
    chi2_mu: float
    chi2_phi: float
    dof_mu: int
    dof_phi: int
    points: list

    def material(self) -> dict:
        """The fitted ``[material]`` block (Table 1 keys of the case schema)."""
        return {k: float(self.params[k]) for k in PAPER_TABLE_1}


def _finite_sigma(s, floor):
    s = np.asarray(s, float)
    return np.where(np.isfinite(s) & (s > 0), s, floor)


def _effective_variance_fit(model, x, y, p0, sigma, n_iter, **kw):
    """curve_fit with errors ``sigma(params)`` that depend on the fit (effective variance:
    the error in x propagated through the model's slope), iterated to a fixed point."""
    popt = np.asarray(p0, float)
    for _ in range(n_iter):
        sig = sigma(popt)
        new, pcov = curve_fit(model, x, y, p0=popt, sigma=sig, absolute_sigma=True,
                              maxfev=20000, **kw)
        done = np.allclose(new, popt, rtol=1e-10, atol=1e-12)
        popt = new
        if done:
            break
    chi2 = float(np.sum(((y - model(x, *popt)) / sig) ** 2))
    return popt, pcov, chi2


def fit_mu(I, mu, sI, smu, p0=(0.25, 0.6, 0.15), n_iter=10):
    """(2.10) by weighted least squares with effective variance; -> (popt, pcov, chi2)."""
    I, mu = np.asarray(I, float), np.asarray(mu, float)
    floor = 1e-3 * max(np.ptp(mu), 1e-3)
    smu = _finite_sigma(smu, floor)
    sI = _finite_sigma(sI, 0.0) if sI is not None else np.zeros_like(I)
    bounds = ([-np.inf, -np.inf, 1e-8], [np.inf, np.inf, np.inf])

    def sigma(p):
        slope = (p[1] - p[0]) * p[2] / (I + p[2]) ** 2  # dmu/dI
        return np.sqrt(smu ** 2 + (slope * sI) ** 2)

    return _effective_variance_fit(mu_of_I, I, mu, p0, sigma, n_iter, bounds=bounds)


def fit_phi(phi, I, sI, sphi=None, p0=(0.82, 0.3)):
    """(2.11) as I = (phi_c - phi)/a, errors in I (+ sphi/a); -> (popt, pcov, chi2)."""
    phi, I = np.asarray(phi, float), np.asarray(I, float)
    sI = _finite_sigma(sI, 1e-3 * max(np.ptp(I), 1e-6))
    sphi = np.zeros_like(phi) if sphi is None else _finite_sigma(sphi, 0.0)

    def model(ph, phi_c, a):
        return (phi_c - ph) / a

    return _effective_variance_fit(model, phi, I, p0,
                                   lambda p: np.sqrt(sI ** 2 + (sphi / p[1]) ** 2), 10)


def fit_points(points: list[SteadyPoint], *, phi_from: str = "phi0") -> FitResult:
    """Fit (2.10) and (2.11) to steady points. ``phi_from``: 'phi0' (the paper) or 'measured'."""
    I = np.array([p.I for p in points])
    sI = np.array([p.sI for p in points])
    mu = np.array([p.mu for p in points])
    smu = np.array([p.smu for p in points])
    if phi_from == "phi0":
        phi, sphi = np.array([p.phi0 for p in points]), None
    else:
        phi, sphi = np.array([p.phi for p in points]), np.array([p.sphi for p in points])
    pm, cm, chi_m = fit_mu(I, mu, sI, smu)
    pp, cp, chi_p = fit_phi(phi, I, sI, sphi)
    params = {"mu_s": pm[0], "mu_d": pm[1], "I0": pm[2], "phi_c": pp[0], "a": pp[1]}
    errs = dict(zip(("mu_s", "mu_d", "I0"), np.sqrt(np.diag(cm))))
    errs.update(zip(("phi_c", "a"), np.sqrt(np.diag(cp))))
    return FitResult({k: float(v) for k, v in params.items()},
                     {k: float(v) for k, v in errs.items()}, cm, cp, chi_m, chi_p,
                     len(points) - 3, len(points) - 2, points)


def table_1_markdown(fit: FitResult) -> str:
    rows = ["| parameter | fitted | std. error | paper (Table 1) | (fitted - paper)/error |",
            "|---|---|---|---|---|"]
    for k, paper in PAPER_TABLE_1.items():
        v, e = fit.params[k], fit.errors[k]
        z = (v - paper) / e if e > 0 else float("nan")
        rows.append(f"| {k} | {v:.4f} | {e:.4f} | {paper} | {z:+.1f} |")
    rows.append("")
    rows.append(f"chi^2/dof of the fit: mu(I) {fit.chi2_mu:.2f}/{fit.dof_mu}, "
                f"Phi(I) {fit.chi2_phi:.2f}/{fit.dof_phi}")
    cm, cp = paper_chi2(fit.points)
    rows.append(f"chi^2 of the paper's Table 1 values against these points: mu(I) {cm:.2f}, "
                f"Phi(I) {cp:.2f} ({len(fit.points)} points)")
    I = [p.I for p in fit.points]
    loose = [k for k in PAPER_TABLE_1 if not fit.errors[k] < 0.5 * abs(fit.params[k])]
    if loose:
        rows.append(f"Not constrained by data with I in [{min(I):.3g}, {max(I):.3g}] "
                    f"(error > 50 %): {', '.join(loose)}; add lower phi0 (larger I) to "
                    "compare.fit_phi0.")
    return "\n".join(rows)


def paper_chi2(points) -> tuple[float, float]:
    """chi^2 of Table 1's (2.10) and (2.11) against the points (same errors as the fit)."""
    P = PAPER_TABLE_1
    I = np.array([p.I for p in points])
    sI = _finite_sigma(np.array([p.sI for p in points]), 1e-12)
    mu = np.array([p.mu for p in points])
    smu = _finite_sigma(np.array([p.smu for p in points]), 1e-12)
    slope = (P["mu_d"] - P["mu_s"]) * P["I0"] / (I + P["I0"]) ** 2
    cm = np.sum((mu - mu_of_I(I, P["mu_s"], P["mu_d"], P["I0"])) ** 2 /
                (smu ** 2 + (slope * sI) ** 2))
    phi0 = np.array([p.phi0 for p in points])
    cp = np.sum(((P["phi_c"] - phi0) / P["a"] - I) ** 2 / sI ** 2)
    return float(cm), float(cp)


def table_1_csv(fit: FitResult) -> str:
    lines = ["parameter,fitted,std_error,paper"]
    for k, paper in PAPER_TABLE_1.items():
        lines.append(f"{k},{fit.params[k]:.6g},{fit.errors[k]:.6g},{paper}")
    return "\n".join(lines) + "\n"


def points_csv(points: list[SteadyPoint]) -> str:
    lines = ["phi0,I,sI,mu,smu,phi,sphi,p,gamma_dot,n_samples"]
    for p in points:
        lines.append(",".join(f"{v:.6g}" for v in (p.phi0, p.I, p.sI, p.mu, p.smu, p.phi,
                                                    p.sphi, p.p, p.gamma_dot)) +
                     f",{p.n_samples}")
    return "\n".join(lines) + "\n"


def figure_1(fit: FitResult, path) -> None:
    """Figure 1: (a) mu(I), (b) phi(I): data with error bars, fitted and paper curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from icidr.provenance import atomic_path

    pts = fit.points
    I = np.array([p.I for p in pts])
    Imax = max(0.3, 1.2 * float(np.nanmax(I))) if len(I) else 0.3
    Ig = np.linspace(1e-4, Imax, 300)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].errorbar(I, [p.mu for p in pts], xerr=[p.sI for p in pts],
                   yerr=[p.smu for p in pts], fmt="o", color="k", label="DEM (this suite)")
    ax[0].plot(Ig, mu_of_I(Ig, *(fit.params[k] for k in ("mu_s", "mu_d", "I0"))), "b-",
               label="(2.10) fitted")
    ax[0].plot(Ig, mu_of_I(Ig, *(PAPER_TABLE_1[k] for k in ("mu_s", "mu_d", "I0"))), "r--",
               label="(2.10) Table 1")
    ax[0].set(xlabel="I", ylabel=r"$\mu$", title="(a)")
    ax[1].errorbar(I, [p.phi0 for p in pts], xerr=[p.sI for p in pts], fmt="o", color="k",
                   label="DEM")
    ax[1].plot(Ig, phi_of_I(Ig, fit.params["phi_c"], fit.params["a"]), "b-", label="fitted")
    ax[1].plot(Ig, phi_of_I(Ig, PAPER_TABLE_1["phi_c"], PAPER_TABLE_1["a"]), "r--",
               label="Table 1")
    ax[1].set(xlabel="I", ylabel=r"$\phi$", title="(b)")
    for a in ax:
        a.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
