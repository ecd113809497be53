"""``icidr loop``: the closed loop in one command (item 5 of issue 8).

steady DEM at ``compare.fit_phi0`` -> fitted [material] (:func:`compare.table1.run_fit`, in
``DIR/fit``) -> iCIDR on the DEM's own rheology -> the transient comparison against the
same DEM repeats as Table 1's (``DIR/dem``, run or reused as by ``icidr validate``), with
Table 1 and the fitted material side by side: the paper's criterion (largest relative
error), the statistical verdict (:mod:`compare.verdict`) and errors relative to the
perturbation amplitudes for each. ``DIR/report.md`` etc. are ``icidr validate``'s for the
case's own material; the loop writes ``loop.md``, ``loop.json``, ``fitted/icidr_nz<N>.nc``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from compare.forward import PARAMS


def _say(msg, progress):
    if progress:
        print(f"loop: {msg}", file=sys.stderr, flush=True)


def run_loop(case, out_dir, *, progress=True, workers=None, repeats=None,
             fit_summary=None) -> dict:
    from compare import verdict as vd
    from compare.forward import TransientData
    from compare.table1 import run_fit
    from compare.validate import (compare_to, dem_ensemble_profiles, perturbation_errors,
                                  run_continuum, validate, verdict)
    from dem import run_ensemble
    from icidr.provenance import versions, write_text_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if fit_summary is None:
        _say("steady DEM fit (icidr fit) in " + str(out / "fit"), progress)
        fit_summary = run_fit(case, out / "fit", progress=progress, workers=workers,
                              repeats=repeats)
    fitted = {k: float(fit_summary["material"][k]) for k in PARAMS}
    _say("transient comparison with the case's material (icidr validate)", progress)
    s1 = validate(case, out, progress=progress, workers=workers, repeats=repeats)
    res = run_ensemble(case, out / "dem", stages=("prepare", "steady", "transient"),
                       workers=workers, progress=False, repeats=repeats)
    ens = dem_ensemble_profiles(case, out / "dem", res.repeats, progress=False)
    data = TransientData.from_ensemble(ens, case)
    nz = max(case.compare.validate_nz)
    sol1 = run_continuum(case, out, nz, progress=False)
    rows = {"Table 1 (case)": {"case": case, "sol": sol1}}
    (out / "fitted").mkdir(exist_ok=True)
    _say("iCIDR on the fitted material", progress)
    try:
        fcase = case.replace({f"material.{k}": v for k, v in fitted.items()})
        rows["fitted (steady DEM)"] = {"case": fcase,
                                      "sol": run_continuum(fcase, out / "fitted", nz,
                                                           progress=False)}
    except Exception as e:  # e.g. a fitted phi_c below the cell's phi0: a row, not a crash
        rows["fitted (steady DEM)"] = {"case": None, "sol": None, "error": repr(e)}
    mats = {"Table 1 (case)": {k: getattr(case.material, k) for k in PARAMS},
            "fitted (steady DEM)": fitted}
    preds, errs = {}, {}
    for lab, r in rows.items():
        if r["sol"] is None:
            continue
        try:
            preds[lab] = data.predict(r["sol"])
        except Exception as e:  # iCIDR stopped before the DEM's last time
            r["error"] = repr(e)
            continue
        tab = compare_to(ens, r["sol"], r["case"])
        r["paper"] = verdict(tab, case.compare.tolerance)
        r["worst"] = tab.worst
        r["pert"] = perturbation_errors(ens, r["sol"], tab, r["case"])
    stats = vd.compare_materials(data, preds, case)
    labels = list(rows)
    lines = ["# icidr loop: steady DEM -> fitted material -> iCIDR -> transient DEM", "",
             f"Fit: `{out / 'fit' / 'table1.md'}`; Table 1's full comparison: `report.md`.", "",
             "| | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for k in PARAMS:
        lines.append(f"| {k} | " + " | ".join(f"{mats[lab][k]:.4g}" for lab in labels) + " |")

    def cell(lab, fn):
        r = rows[lab]
        if "error" in r or lab not in stats:
            return "not evaluated: " + r.get("error", "")
        return fn(r, stats[lab])

    lines += [
        "| paper's criterion (largest relative error, our reading of the normalisation) | " +
        " | ".join(cell(lab, lambda r, s: f"{100 * r['worst'][0]:.2f} % ({r['worst'][1]} at "
                                          f"t = {r['worst'][2]:g})") for lab in labels) + " |",
        "| max error / a-hat (u), / b-hat (w), / phi perturbation | " +
        " | ".join(cell(lab, lambda r, s: ", ".join(f"{100 * r['pert'][f]['relative']:.0f} %"
                                                    for f in ("u", "w", "phi")))
                   for lab in labels) + " |",
        "| statistic T (bootstrap SD) | " +
        " | ".join(cell(lab, lambda r, s: f"{s['statistic']:.1f} "
                                          f"({s.get('statistic_bootstrap_sd', float('nan')):.1f})")
                   for lab in labels) + " |",
        "| p-value | " + " | ".join(cell(lab, lambda r, s: f"{s['p_value']:.4f}")
                                    for lab in labels) + " |",
        f"| statistical verdict (alpha = {case.compare.alpha:g}) | " +
        " | ".join(cell(lab, lambda r, s: s["verdict"]) for lab in labels) + " |",
        ""]
    if stats:
        lines += vd.explanation(next(iter(stats.values())))
    write_text_atomic(out / "loop.md", "\n".join(lines) + "\n")
    for s in stats.values():
        s.pop("residuals_se", None)
    summary = {"fitted_material": fitted, "fit_params": fit_summary.get("params"),
               "statistics": stats,
               "paper_criterion": {lab: r.get("paper") for lab, r in rows.items()},
               "errors": {lab: r.get("error") for lab, r in rows.items() if "error" in r},
               "validate_verdict": s1["verdict"], "wall_s": time.perf_counter() - t0,
               "versions": versions()}
    write_text_atomic(out / "loop.json", json.dumps(summary, indent=1, default=float))
    _say(f"report: {out / 'loop.md'}", progress)
    return summary
