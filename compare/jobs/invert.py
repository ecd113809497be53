"""Material parameters from the transient DEM: iCIDR as the forward model.

The objective is the consistency statistic of :mod:`compare.stats.consistency` itself,

    chi^2(theta) = (ybar - mu(theta))^T (Sigma_lambda / R)^-1 (ybar - mu(theta)) = T(theta),

a generalised (bounded, weighted) least-squares fit with the shrunk covariance of the DEM
mean (fixed: estimated once from the repeats). So the inverted material has, by
construction, the smallest statistic of all materials, and its verdict is the test of the
whole model family at its best.

Fitting and the "not constrained" rule are :func:`compare.stats.profile.fit`. An iCIDR solve is
~0.4 s and least squares with finite differences through an integrator with rtol = 1e-6 is
noise-dominated, so the fit is Gauss-Newton: at the current theta_k, one solve for
mu(theta_k) and ten for the central-difference Jacobian J_k (:meth:`ForwardModel.jacobian`),
then :func:`compare.stats.profile.fit` of the linearised residuals
``W (ybar - mu_k - J_k (theta - theta_k))`` inside a trust box; the step is accepted when the
true statistic drops (else the box is halved). At convergence the same function is called
once more on the linearisation at the best fit with the full bounds: its covariance is the
inverse Fisher matrix, its profile intervals and its "not constrained" verdicts are those
of the Gauss-Newton (linearised) residuals around the best fit.

**Errors.** The Fisher errors (the covariance of that fit, (J^T C^-1 J)^-1 with the shrunk C)
are optimistic: C is estimated from the same R repeats. On synthetic ensembles
(bench/calibration.py) their 95 % intervals cover the truth in only 64-71 % of
ensembles. The errors the report quotes are therefore the delete-one **jackknife over
repeats** of the whole estimate (covariance re-estimated without each repeat; linearised
refits with the best fit's J, no extra solves), with Student t_{R-1} quantiles: 92-98.5 %
coverage of the 95 % interval on the same ensembles. Its intervals and the "not
constrained" rule are :func:`compare.stats.profile.fit` of the quadratic (Gauss-Newton) chi^2
around the best fit with the jackknife covariance, with the inversion's bounds, at
``delta = t_{R-1}(0.8413)^2`` (68.3 %).

``bootstrap``: refits over repeats resampled with replacement; each refit re-estimates the
covariance and is a frozen-Jacobian Gauss-Newton from the best fit (J of the best fit, one
solve per iteration, at most ``boot_iter`` iterations).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from compare.stats.consistency import whitener
from compare.stats.forward import BOUNDS, PARAMS, BlowUp
from compare.stats.profile import fit as profile_fit


@dataclass
class Inversion:
    """Best fit (a :class:`compare.stats.profile.FitResult`), its statistic, and the path."""

    result: object
    theta: np.ndarray
    statistic: float
    names: tuple
    n_iter: int
    history: list = field(default_factory=list)
    jacobian: np.ndarray | None = None
    bootstrap: np.ndarray | None = None   # (n_boot, n_params) refits
    converged: bool = True
    mu_best: np.ndarray | None = None     # prediction at the best fit (m,)
    honest: object = None                 # FitResult with the jackknife covariance
    jackknife: np.ndarray | None = None   # (R, n_params) delete-one refits

    def bootstrap_sd(self) -> dict:
        if self.bootstrap is None or len(self.bootstrap) < 2:
            return {}
        return {n: float(np.std(self.bootstrap[:, k], ddof=1)) for k, n in
                enumerate(self.names)}


def _bounds(names, bounds):
    b = {**BOUNDS, **(bounds or {})}
    return np.array([b[n][0] for n in names]), np.array([b[n][1] for n in names])


def _start(names, theta0, lo, hi, fixed) -> np.ndarray:
    """theta0 clipped to the bounds, the ``fixed`` parameters set."""
    th = np.clip(np.asarray(theta0, float).copy(), lo, hi)
    for k, n in enumerate(names):
        if n in fixed:
            th[k] = fixed[n]
    return th


def _statistic(W, ybar, model, theta) -> float:
    """The objective ||W (ybar - mu(theta))||^2 = T(theta); inf where iCIDR blows up."""
    try:
        return float(np.sum(W(ybar - model(theta).ravel()) ** 2))
    except BlowUp:
        return np.inf


def _linearised(W, ybar, model, th, J):
    """The whitened residuals of the linearisation at ``th``, theta -> W (ybar - mu(th) -
    J (theta - th)), and W J (one solve for mu(th))."""
    A = W.matrix(J)
    r0 = W(ybar - model(th).ravel())
    th_k = th.copy()
    return (lambda theta: r0 - A @ (np.asarray(theta) - th_k)), A


def _small_step(A, th, new, tol) -> bool:
    """Every free step below ``tol`` of its Fisher standard deviation (from W J = ``A``)."""
    sd = np.sqrt(np.clip(np.diag(np.linalg.pinv(A.T @ A)), 0, None))
    return bool(np.all(np.abs(new - th) <= tol * np.where(sd > 0, sd, np.inf)))


def gauss_newton(ybar, W, model, theta0, *, fixed=None, bounds=None, max_iter=12, tol=0.02,
                 dT=0.1, jac=None, refresh_jacobian=True, delta=1.0, trust=0.25,
                 profile=True):
    """Minimise ||W(ybar - model(theta))||^2 (module doc); -> Inversion.

    ``tol``: stop when every free step is below ``tol`` Fisher standard deviations, or the
    statistic drops by less than ``dT`` (0.1: a tenth of the Delta chi^2 of one sigma). ``trust``: initial half-width of the trust box,
    as a fraction of each parameter's bound range. ``profile=False`` skips the profile
    intervals of the Fisher fit (calibration runs that only need the jackknife).
    """
    names = model.names
    lo, hi = _bounds(names, bounds)
    fixed = dict(fixed or {})
    th = _start(names, theta0, lo, hi, fixed)

    def stat(theta):
        return _statistic(W, ybar, model, theta)

    T = stat(th)
    if not np.isfinite(T):
        raise BlowUp(f"iCIDR blows up at the start {dict(zip(names, th))}")
    radius = trust * (hi - lo)
    history = [(th.copy(), T)]
    J, converged, it = jac, False, 0
    for it in range(1, max_iter + 1):
        if J is None or refresh_jacobian:
            J = model.jacobian(th)
        lin, A = _linearised(W, ybar, model, th, J)
        step_fit = profile_fit(lin, th, names, np.maximum(lo, th - radius),
                               np.minimum(hi, th + radius), fixed=fixed, delta=delta,
                               max_steps=0)
        new = np.array([step_fit.params[n] for n in names])
        Tn = stat(new)
        if Tn <= T + 1e-9 * max(T, 1.0):  # descent (or a round-off tie at the minimum)
            done = _small_step(A, th, new, tol) or T - Tn < dT
            th, T = new, min(T, Tn)
            history.append((th.copy(), T))
            if done:
                converged = True
                break
            radius = np.minimum(radius * 2.0, hi - lo)
        else:
            radius = radius / 4.0
            if np.all(radius < 1e-6 * (hi - lo)):
                converged = True  # no descent left in the box
                break
    J = model.jacobian(th) if refresh_jacobian or J is None else J
    lin, _ = _linearised(W, ybar, model, th, J)
    final = profile_fit(lin, th, names, lo, hi, fixed=fixed, delta=delta,
                        max_steps=40 if profile else 0)
    inv = Inversion(final, th, T, names, it, history, J, None, converged)
    inv.mu_best = model(th).ravel()
    return inv


def bootstrap_refits(data, model, inv: Inversion, n_boot: int, *, rng=2, fixed=None,
                     bounds=None, boot_iter: int = 3) -> np.ndarray:
    """(n_boot, n_params) refits over repeats resampled with replacement (module doc)."""
    rng = np.random.default_rng(rng)
    R = data.n
    out = []
    for _ in range(n_boot):
        idx = rng.integers(0, R, size=R)
        Yb = data.flat(idx)
        try:
            Wb = whitener(Yb)
            r = gauss_newton(Yb.mean(axis=0), Wb, model, inv.theta, fixed=fixed,
                             bounds=bounds, max_iter=boot_iter, jac=inv.jacobian,
                             refresh_jacobian=False, profile=False)
            out.append(r.theta)
        except BlowUp:
            continue
    return np.array(out)


def interval_delta(R: int, level: float = 0.6827) -> float:
    """Delta chi^2 of a two-sided Student-t_{R-1} interval at ``level``."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + level / 2, R - 1) ** 2)


def jackknife(data, inv: Inversion, *, fixed=None, bounds=None, level: float = 0.6827):
    """Delete-one jackknife over repeats (module doc); sets ``inv.jackknife`` and
    ``inv.honest`` (a FitResult from :func:`compare.stats.profile.fit`) and returns ``inv``."""
    names = inv.names
    fixed = dict(fixed or {})
    free = [k for k, n in enumerate(names) if n not in fixed]
    R = data.n
    J = inv.jacobian[:, free]
    mu = inv.mu_best
    loo = []
    for i in range(R):
        Y = data.flat(np.delete(np.arange(R), i))
        W = whitener(Y)
        step = np.linalg.lstsq(W.matrix(J), W(Y.mean(axis=0) - mu), rcond=None)[0]
        th = inv.theta.copy()
        th[free] += step
        loo.append(th)
    loo = np.array(loo)
    d = loo[:, free] - loo[:, free].mean(axis=0)
    V = (R - 1) / R * d.T @ d
    # C^T C = pinv(V). With R <= the free parameters V is singular: its null directions
    # cost nothing in quad, so their intervals come out "not constrained" (rightly).
    lam, U = np.linalg.eigh(V)
    keep = lam > 1e-12 * max(lam.max(), 0.0)
    C = (U[:, keep] / np.sqrt(lam[keep])).T
    best = inv.theta.copy()
    lo, hi = _bounds(names, bounds)

    def quad(theta):
        return C @ (np.asarray(theta, float)[free] - best[free])

    inv.jackknife = loo
    inv.honest = profile_fit(quad, best, names, lo, hi, fixed=fixed,
                             delta=interval_delta(R, level))
    return inv


def invert_data(data, model, theta0=None, *, fixed=None, bounds=None, n_boot: int = 0,
                max_iter: int = 12, delta: float = 1.0, profile: bool = True,
                level: float = 0.6827) -> Inversion:
    """Invert :class:`compare.stats.forward.TransientData` with a :class:`ForwardModel`."""
    Y = data.flat()
    W = whitener(Y)
    theta0 = model.theta() if theta0 is None else theta0
    inv = gauss_newton(Y.mean(axis=0), W, model, theta0, fixed=fixed, bounds=bounds,
                       max_iter=max_iter, delta=delta, profile=profile)
    jackknife(data, inv, fixed=fixed, bounds=bounds, level=level)
    if n_boot:
        inv.bootstrap = bootstrap_refits(data, model, inv, n_boot, fixed=fixed, bounds=bounds)
    return inv


class LinearModel:
    """theta -> mu0 + J (theta - theta0): the linearised forward model (same interface as
    :class:`compare.stats.forward.ForwardModel`), for many-ensemble calibration runs."""

    def __init__(self, names, theta0, mu0, J):
        self.names = tuple(names)
        self.theta0, self.mu0, self.J = np.asarray(theta0, float), np.asarray(mu0), J
        self.n_solves = 0

    def theta(self):
        return self.theta0.copy()

    def __call__(self, theta):
        return self.mu0 + self.J @ (np.asarray(theta, float) - self.theta0)

    def jacobian(self, theta):
        return self.J


__all__ = ["LinearModel", "PARAMS", "Inversion", "bootstrap_refits", "gauss_newton", "invert_data"]


# -- `icidr invert`: the command ------------------------------------------------------------

def transient_data(case, out_dir, *, progress=True, workers=None, repeats=None, dask=None):
    """The case's DEM ensemble (run, or reused from ``out_dir/dem`` as ``icidr validate``
    leaves it) as :class:`compare.stats.forward.TransientData`."""
    return checked_transient_data(case, out_dir, progress=progress, workers=workers,
                                  repeats=repeats, dask=dask)[0]


def checked_transient_data(case, out_dir, *, progress=True, workers=None, repeats=None,
                           dask=None):
    """(:class:`compare.stats.forward.TransientData` of the intact repeats, their failures:
    :func:`compare.cg.integrity.failures`, damaged and failed repeats by name)."""
    from pathlib import Path

    from compare.stats.forward import TransientData
    from compare.cg.integrity import checked_ensemble, failures
    from compare.jobs.job import TRANSIENT, ensemble

    out = Path(out_dir)
    res = ensemble(case, out / "dem", TRANSIENT, workers=workers, progress=progress,
                   repeats=repeats, dask=dask)
    checked = checked_ensemble(case, res.repeats)
    return TransientData.from_ensemble(checked.ensemble, case), failures(checked)


def steady_fit_material(fit_dir):
    """The [material] of an ``icidr fit`` output directory (its summary.json), or None."""
    import json
    from pathlib import Path

    if fit_dir is None:
        return None
    p = Path(fit_dir) / "summary.json"
    if not p.exists():
        from icidr.case import CaseError

        raise CaseError(f"--fit {str(fit_dir)!r}: no summary.json of `icidr fit` there")
    s = json.loads(p.read_text())
    return {k: float(s["material"][k]) for k in PARAMS}, s


def parse_also(items) -> dict:
    """``["a=0.2", "mu_s=0.2,mu_d=0.5"]`` -> {label: {name: value}}."""
    from icidr.case import CaseError

    out = {}
    for text in items or ():
        d = {}
        for part in text.split(","):
            k, _, v = part.partition("=")
            k = k.strip()
            if k not in PARAMS:
                raise CaseError(f"--also {text!r}: unknown parameter {k!r}; allowed: "
                                f"{', '.join(PARAMS)}")
            try:
                d[k] = float(v)
            except ValueError:
                raise CaseError(f"--also {text!r}: {v!r} is not a number") from None
        out[text] = d
    return out


def comparison_table(names, columns: dict, stats: dict, alpha) -> list[str]:
    """Markdown: parameters as rows, one column per material (already formatted strings),
    then the statistic, p-value and verdict of each."""
    from compare.stats import verdict as vd
    labels = list(columns)
    first = labels[0]
    rows = ["| | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for n in names:
        rows.append(f"| {n} | " + " | ".join(columns[c].get(n, "") for c in labels) + " |")

    def cell(lab, what):
        r = stats[lab]
        if what == "T":
            return vd.statistic_text(r)
        if what == "dT":
            return "—" if lab == first else vd.delta_text(r)
        if what == "p":
            return vd.p_text(r["p_value"])
        return r["verdict"]

    rows.append("| statistic T ± SD | " + " | ".join(cell(c, "T") for c in labels) + " |")
    rows.append(f"| T - T({first}) ± paired SD | " +
                " | ".join(cell(c, "dT") for c in labels) + " |")
    rows.append("| p-value | " + " | ".join(cell(c, "p") for c in labels) + " |")
    rows.append(f"| verdict (alpha = {alpha:g}) | " + " | ".join(cell(c, "v") for c in labels)
                + " |")
    return rows


def materials(names, theta_case, theta_inverted, steady, also) -> dict:
    """{label: {parameter: value}}: the case's Table 1, the steady fit (if any), the
    transient inversion and each ``--also`` variant of Table 1, in that order."""
    mats = {"Table 1 (case)": dict(zip(names, theta_case))}
    if steady is not None:
        mats["steady fit"] = {k: float(steady[k]) for k in names}
    mats["transient inversion"] = dict(zip(names, theta_inverted))
    for lab, over in parse_also(also).items():
        mats[lab] = {**mats["Table 1 (case)"], **over}
    return mats


def _predictions(model, mats: dict):
    """iCIDR at each material; a material iCIDR cannot run (blow-up, bad case) goes into
    ``failed`` {label: error}, a row of the report, not a crash."""
    preds, failed = {}, {}
    for lab, m in mats.items():
        try:
            preds[lab] = model([m[k] for k in model.names])
        except Exception as e:
            failed[lab] = repr(e)
    return preds, failed


def material_columns(names, mats: dict, inv: Inversion, steady_summary) -> dict:
    """The comparison table's cells {label: {parameter: text}}: values, the steady fit's
    errors (or 'not constrained'), the inversion's jackknife errors with Fisher and
    bootstrap errors beside them."""
    boot_sd, honest, fisher = inv.bootstrap_sd(), inv.honest, inv.result
    cols = {}
    for lab, mat in mats.items():
        if lab == "steady fit" and steady_summary is not None and "errors" in steady_summary:
            e, p = steady_summary["errors"], steady_summary["params"]
            cols[lab] = {n: (f"{mat[n]:.4f} ± {e[n]:.4f}" if p.get(n) is not None and e.get(n)
                             else f"not constrained (material.toml: {mat[n]:.4g})")
                         for n in names}
        elif lab == "steady fit":
            cols[lab] = {n: f"{mat[n]:.4f}" for n in names}
        elif lab == "transient inversion":
            cols[lab] = {}
            for n in names:
                txt = honest.formatted(n)
                if honest.constrained(n):
                    txt += f" (Fisher ± {fisher.errors.get(n, float('nan')):.4f}" + (
                        f", bootstrap ± {boot_sd[n]:.4f})" if n in boot_sd else ")")
                cols[lab][n] = txt
        else:
            cols[lab] = {n: f"{mat[n]:g}" for n in names}
    return cols


def _interval_and_correlation_rows(inv: Inversion, names) -> list[str]:
    """Markdown: the Fisher profile intervals of the linearised fit and the jackknife
    correlations of the inversion."""
    lines = ["Fisher profile intervals (68.3 %, linearised residuals around the best fit):",
             "", "| parameter | best | interval | constrained |", "|---|---|---|---|"]
    for n in names:
        iv = inv.result.intervals[n]
        end = [f"{x:.4g}" if np.isfinite(x) else "open (not closed inside the bounds)"
               for x in (iv.lo, iv.hi)]
        lines.append(f"| {n} | {iv.best:.4g} | [{end[0]}, {end[1]}] | "
                     f"{'yes' if iv.constrained else 'no'} |")
    hn, cc = inv.honest.names, inv.honest.corr
    lines += ["", "Correlations of the inversion (jackknife):", "",
              "| | " + " | ".join(hn) + " |", "|---|" + "---|" * len(hn)]
    for i, n in enumerate(hn):
        lines.append(f"| {n} | " + " | ".join(f"{cc[i, j]:+.2f}" for j in range(len(hn)))
                     + " |")
    return lines


def invert_markdown(data, model, inv: Inversion, table, stats: dict, failed: dict,
                    work: dict) -> str:
    """invert.md: the comparison table, the error method, intervals, correlations, the
    verdict at the inverted material and the work done (``work``: solves and seconds)."""
    from compare.stats import verdict as vd
    names = model.names
    at_inv = vd.per_field_markdown(stats["transient inversion"])
    lines = ["# icidr invert: the material from the transient DEM (iCIDR as forward model)", "",
             f"{data.n} DEM repeats, {data.flat().shape[1]} values (phi, u, w at t = "
             f"{', '.join(f'{t:g}' for t in data.t_case)}; the DEM bins). Objective: the "
             "consistency statistic T itself (generalised least squares with the repeats' "
             "shrunk covariance, fixed), bounds "
             + ", ".join(f"{n} in [{BOUNDS[n][0]:g}, {BOUNDS[n][1]:g}]" for n in names) + ".",
             "", *table, "",
             "Inversion errors: **linearised** delete-one jackknife over the repeats (covariance "
             "re-estimated each time, but the refits are linear about the best fit, with its "
             "Jacobian: no iCIDR solve per deletion; where the mu_d-I0 valley is curved these "
             "intervals are approximate), Student t_{R-1}, 68.3 % intervals; 'not constrained' "
             "by the rule of "
             "`compare.stats.profile` (interval does not close inside the bounds, or best fit on a "
             "bound), applied to the quadratic (Gauss-Newton, linearised) chi^2 around the best "
             "fit. The Fisher errors beside them use the same covariance as the fit and are "
             "optimistic (95 % intervals cover 64-71 % on synthetic ensembles, the jackknife "
             "92-98.5 %, bench/calibration.py).", "",
             *_interval_and_correlation_rows(inv, names),
             "", "At the inverted material. " + at_inv[0], *at_inv[1:],
             "", *vd.explanation(stats["transient inversion"]), "",
             f"Gauss-Newton: {inv.n_iter} iterations, converged: {inv.converged}; "
             f"{work['n_fit']} iCIDR solves (nz = {model.case.continuum.nz}) in "
             f"{work['t_fit']:.1f} s wall. The p-value at the inverted material is not "
             "adjusted for the 5 fitted parameters (the material was chosen to minimise T on "
             "these repeats, so it is smaller than a fresh test would give)"
             + (f"; bootstrap {work['n_boot']} refits ({len(inv.bootstrap)} succeeded) "
                f"{model.n_solves - work['n_fit']} solves in {work['t_boot']:.1f} s"
                if work["n_boot"] else "") + "."]
    if failed:
        lines += ["", "Not evaluated (iCIDR failed): " + "; ".join(f"{k}: {v}" for k, v in
                                                                 failed.items())]
    return "\n".join(lines) + "\n"


def invert_summary(case, model, mats: dict, stats: dict, inv: Inversion, failed: dict,
                   work: dict) -> dict:
    """invert.json: the materials, their statistics, the inverted material with its
    jackknife, Fisher and bootstrap errors, the verdict and the work done."""
    from icidr.provenance import versions

    names, honest, fisher = model.names, inv.honest, inv.result
    best = stats["transient inversion"]
    return {
        "materials": mats, "statistics": stats,
        "inverted": {n: float(inv.theta[k]) for k, n in enumerate(names)},
        "inverted_errors_jackknife": {n: honest.errors.get(n, float("nan")) for n in names},
        "inverted_errors_method": "delete-one jackknife, linearised about the best fit "
                                  "(covariance re-estimated, Jacobian held fixed)",
        "inverted_errors_fisher": {n: fisher.errors.get(n, float("nan")) for n in names},
        "inverted_errors_bootstrap": inv.bootstrap_sd(),
        "not_constrained": [n for n in names if not honest.constrained(n)],
        "statistical_verdict": best["verdict"], "statistic": best["statistic"],
        "statistic_sd": best["statistic_sd"], "p_value": best["p_value"],
        "p_value_note": "not adjusted for the fitted parameters (the inverted material was "
                        "chosen to minimise T on these repeats)",
        "alpha": case.compare.alpha,
        "n_solves_fit": work["n_fit"], "n_solves_total": model.n_solves,
        "wall_s_fit": work["t_fit"], "wall_s_bootstrap": work["t_boot"],
        "wall_s_total": work["t_total"],
        "iterations": inv.n_iter, "converged": inv.converged, "failed": failed,
        "case": case.to_toml(), "versions": versions(),
    }


def _require_repeats(case, asked: int, *, usable: int | None = None, where=None) -> None:
    """At least ``compare.min_repeats`` repeats asked for (else CaseError, before any DEM
    run) and usable (else RunFailed): the errors are a jackknife over repeats."""
    need = case.compare.min_repeats
    if asked < need:
        from icidr.case import CaseError

        raise CaseError(f"dem.repeats = {asked}: icidr invert needs at least "
                        f"compare.min_repeats = {need} repeats (its errors are a jackknife "
                        "over repeats and its verdicts need that many)")
    if usable is not None and usable < need:
        from icidr.errors import RunFailed

        raise RunFailed(f"only {usable} of {asked} DEM repeats usable in {where}: icidr "
                        f"invert needs compare.min_repeats = {need}")


def run_invert(case, out_dir, *, fit_dir=None, n_boot=0, also=(), progress=True,
               workers=None, repeats=None, fit_material=None, dask=None) -> dict:
    """``icidr invert``: write invert.md, invert.json, material_inverted.toml; -> summary."""
    import json
    import time
    from pathlib import Path

    from compare.jobs.job import Progress
    from compare.stats import verdict as vd
    from compare.stats.forward import ForwardModel
    from icidr.case import to_toml
    from icidr.provenance import write_text_atomic

    say = Progress.of(progress, "invert")
    out = Path(out_dir)
    _require_repeats(case, repeats or case.dem.repeats)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    data, bad = checked_transient_data(case, out, progress=say, workers=workers,
                                       repeats=repeats, dask=dask)
    _require_repeats(case, repeats or case.dem.repeats, usable=data.n, where=out / "dem")
    model = ForwardModel(case, data)
    theta1 = model.theta()
    say(f"{data.n} repeats, {data.flat().shape[1]} values; Gauss-Newton from the case's "
        "[material]")
    t0 = time.perf_counter()
    inv = invert_data(data, model, theta1)
    work = {"t_fit": time.perf_counter() - t0, "n_fit": model.n_solves, "t_boot": 0.0,
            "n_boot": n_boot}
    if n_boot:
        t0 = time.perf_counter()
        inv.bootstrap = bootstrap_refits(data, model, inv, n_boot)
        work["t_boot"] = time.perf_counter() - t0
    steady, steady_summary = fit_material, None
    if steady is None and fit_dir is not None:
        steady, steady_summary = steady_fit_material(fit_dir)
    mats = materials(model.names, theta1, inv.theta, steady, also)
    preds, failed = _predictions(model, mats)
    stats = vd.compare_materials(data, preds, case)
    cols = {k: v for k, v in material_columns(model.names, mats, inv, steady_summary).items()
            if k in stats}
    table = comparison_table(model.names, cols, {k: stats[k] for k in cols}, case.compare.alpha)
    write_text_atomic(out / "invert.md", invert_markdown(data, model, inv, table, stats, failed,
                                                         work) + "".join(
        ["\n## Failed and damaged repeats (left out)\n\n"] * bool(bad) +
        [f"- {why}\n" for why in bad.values()]))
    summary = invert_summary(case, model, mats, stats, inv, failed,
                             {**work, "t_total": time.perf_counter() - t_all})
    summary.update({"repeats_failed": list(bad), "failures": bad})
    write_text_atomic(out / "material_inverted.toml",
                      "# Fitted by `icidr invert` to the transient DEM (iCIDR forward model).\n"
                      "# Parameters reported 'not constrained' are best-fit values without "
                      "meaning.\n" + to_toml({"material": summary["inverted"]}))
    for k in stats:
        stats[k].pop("residuals_se", None)
    write_text_atomic(out / "invert.json", json.dumps(summary, indent=1, default=float))
    say(f"report: {out / 'invert.md'}")
    return summary
