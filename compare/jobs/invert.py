"""``icidr invert``: the material fitted to the transient DEM with iCIDR as the forward model
(:mod:`compare.stats.inversion`), beside the case's, the steady fit's and other materials;
invert.md, invert.json, material_inverted.toml."""

from __future__ import annotations

import numpy as np

from compare.stats.forward import BOUNDS, PARAMS
from compare.stats.inversion import Inversion, bootstrap_refits, invert_data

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
