"""``icidr paper --out DIR``: every figure and table the suite covers, in one Markdown report.

Figures 2, 3, 4a, 4b, 6, 7 come from ``continuum.figures.make_figures`` (with the numbers
it measured); Table 1 and Figure 1 from :mod:`compare.table1` (steady DEM fit); Figure 8
and its errors from :mod:`compare.validate`. Each item is shown beside the paper's
published value where the text gives one. ``quick``: the continuum's quick figures and
DEM ensembles of 2 repeats (numbers then only indicative).
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

from icidr import errors
from icidr.case import load_case, packaged_case
from icidr.provenance import begin_results, finish_results, versions, write_text_atomic

PAPER_CLAIMS = {
    "Figure 1 / Table 1": "mu_s = 0.248, mu_d = 0.588, I0 = 0.145, phi_c = 0.817, a = 0.314 "
                          "(steady DEM, phi0 in 0.76-0.80)",
    "Figure 4a": "Chebyshev Nz = 201 mu(I),Phi(I) run blows up at t* = 0.01052",
    "Figure 4b": "t* decreases as Nz grows (ill-posed)",
    "Figures 6, 7": "iCIDR Nz = 47 and 201 on top of each other; steady by t ~ 10; "
                    "fig. 7 |w|max has a local maximum near t = 3",
    "Figure 8": "iCIDR and DEM (10 repeats) differ by < 2.5 % relative error",
}


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def _continuum_section(out: Path, quick: bool, case, progress, workers):
    from continuum.figures import make_figures

    res = make_figures(out / "continuum", quick=quick)
    lines = ["| item | this suite |", "|---|---|"]
    for k, v in res.items():
        if isinstance(v, (str, Path)) and str(v).endswith(".png"):
            lines.append(f"| {k} | ![{k}]({_rel(Path(v), out)}) |")
        else:
            lines.append(f"| {k} | {v} |")
    lines += ["", "Paper: " + "; ".join(f"{k}: {PAPER_CLAIMS[k]}" for k in
                                        ("Figure 4a", "Figure 4b", "Figures 6, 7")), ""]
    return {k: str(v) for k, v in res.items()}, lines


def _fit_section(out: Path, quick: bool, case, progress, workers):
    from compare.table1 import run_fit

    # the DEM of Figure 8's case (the steady stage does not depend on [initial])
    fit_dir = begin_results(out / "fit")
    s = run_fit(case, fit_dir, progress=progress, workers=workers)
    finish_results(fit_dir, [p for p in fit_dir.iterdir() if p.is_file()], "icidr fit")
    return ({"params": s["params"], "errors": s["errors"]},
            [(out / "fit" / "table1.md").read_text(), "", "![Figure 1](fit/fig1.png)", "",
             f"Paper: {PAPER_CLAIMS['Figure 1 / Table 1']}", ""])


def _validate_section(out: Path, quick: bool, case, progress, workers):
    from compare.validate import validate

    s = validate(case, out / "validate", progress=progress, workers=workers)
    return ({k: s[k] for k in ("verdict", "worst_relative_error", "worst_field", "worst_time")},
            [f"**{s['verdict']}**", "", "![Figure 8](validate/fig8.png)", "",
             "Full error table: [validate/report.md](validate/report.md)", "",
             f"Paper: {PAPER_CLAIMS['Figure 8']}", ""])


SECTIONS = (  # (summary key, heading, builder -> (summary value, Markdown lines))
    ("continuum", "Figures 2, 3, 4a, 4b, 6, 7 (continuum)", _continuum_section),
    ("fit", "Table 1 and Figure 1 (steady DEM fit of (2.10), (2.11))", _fit_section),
    ("validate", "Figure 8 (transient DEM vs iCIDR)", _validate_section),
)


def make_paper(out_dir, *, quick=False, progress=True, workers=None) -> dict:
    """Every section into ``out_dir`` (a failed section is reported and the others go on:
    ``summary[<section>_error]``); ``COMPLETE`` only when every section was produced."""
    out = begin_results(out_dir)
    lines = ["# icidr paper: the figures and tables of Schaeffer et al. (2019) the suite covers",
             "", "Each item beside the paper's published value (the text's numbers).", ""]
    summary = {}
    t0 = time.perf_counter()
    case = load_case(packaged_case("fig8_validate"), {"dem.repeats": 2} if quick else {})
    for key, heading, build in SECTIONS:
        lines += [f"## {heading}", ""]
        try:
            summary[key], body = build(out, quick, case, progress, workers)
            lines += body
        except Exception as e:  # report it and go on with the other sections
            summary[f"{key}_error"] = f"{type(e).__name__}: {e}"
            lines += [f"**Not produced: {type(e).__name__}: {e}**", ""]
            print(f"paper: section {key} failed: {type(e).__name__}: {e}", file=sys.stderr)
            if errors.DEBUG:
                traceback.print_exc()
    summary["wall_s"] = time.perf_counter() - t0
    lines += [f"Wall time {summary['wall_s']:.0f} s. Versions: " +
              ", ".join(f"{k} {v}" for k, v in versions().items()), ""]
    write_text_atomic(out / "report.md", "\n".join(lines))
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, default=str))
    if not any(k.endswith("_error") for k in summary):
        finish_results(out, ["report.md", "summary.json"], "icidr paper")
    if progress:
        print(f"paper: report in {out / 'report.md'}", file=sys.stderr)
    return summary
