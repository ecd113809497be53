"""``icidr paper --out DIR``: every figure and table the suite covers, in one Markdown report.

Figures 2, 3, 4a, 4b, 6, 7 come from ``continuum.figures.make_figures`` (with the numbers
it measured); Table 1 and Figure 1 from :mod:`compare.jobs.table1` (steady DEM fit); Figure 8
and its errors from :mod:`compare.jobs.validate`. Each item is a row of a table
(:mod:`compare.jobs.report_rows`): the quantity in words, our value rounded to its precision
with its error or tolerance, the paper's value, agrees / disagrees. A section that fails is
reported and the others go on; ``icidr paper`` then exits 3 and writes no ``COMPLETE``.
``quick``: the continuum's quick figures and DEM ensembles of 2 repeats (numbers then only
indicative).
"""

from __future__ import annotations

import json
import time
import traceback
from pathlib import Path

from compare.jobs import report_rows as rows
from compare.jobs.job import Progress, complete
from icidr import errors
from icidr.case import load_case, packaged_case
from icidr.provenance import begin_results, versions, write_text_atomic


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def _continuum_section(out: Path, quick: bool, case, progress, workers, dask):
    from continuum.figures import make_figures

    res = make_figures(out / "continuum", quick=quick)
    pics = [f"![{k}]({_rel(Path(v), out)})" for k, v in res.items()
            if isinstance(v, (str, Path)) and str(v).endswith(".png")]
    return ({k: v for k, v in res.items()}, rows.continuum_rows(res),
            ["", " ".join(pics), ""] if pics else [])


def _fit_section(out: Path, quick: bool, case, progress, workers, dask):
    from compare.jobs.table1 import run_fit

    # the DEM of Figure 8's case (the steady stage does not depend on [initial])
    fit = run_fit(case, out / "fit", progress=progress, workers=workers, dask=dask)
    keep = {"params": fit.params, "errors": fit.errors}
    bad = fit.unfinished + fit.damaged_repeats
    if bad:
        keep["failed"] = (f"{len(bad)} steady DEM repeat(s) did not finish or are damaged: "
                          f"{', '.join(bad)}")
    return (keep, rows.fit_rows(fit.summary),
            ["", f"Agrees: within {rows.N_SIGMA:g} standard errors of the paper's value. "
             "Full table with profile intervals: [fit/table1.md](fit/table1.md).", "",
             "![Figure 1](fit/fig1.png)", ""])


def _validate_section(out: Path, quick: bool, case, progress, workers, dask):
    from compare.jobs.validate import validate

    s = validate(case, out / "validate", progress=progress, workers=workers,
                 dask=dask).summary
    keys = ("verdict", "worst_relative_error", "worst_field", "worst_time",
            "statistical_verdict", "statistic", "p_value", "alpha")
    keep = {k: s[k] for k in keys if k in s}
    if s.get("repeats_failed"):  # the verdict stands on the others; the run is incomplete
        from compare.cg.integrity import first_failure

        keep["failed"] = (f"{len(s['repeats_failed'])} DEM repeat(s) failed or damaged: "
                          f"{', '.join(s['repeats_failed'])}; first: {first_failure(s)}")
    return (keep, rows.validate_rows(s),
            ["", "![Figure 8](validate/fig8.png)", "",
             "Full error table and the statistical test: "
             "[validate/report.md](validate/report.md)", ""])


SECTIONS = (  # (summary key, heading, builder -> (summary value, rows, Markdown lines))
    ("continuum", "Figures 2, 3, 4a, 4b, 6, 7 (continuum)", _continuum_section),
    ("fit", "Table 1 and Figure 1 (steady DEM fit of (2.10), (2.11))", _fit_section),
    ("validate", "Figure 8 (transient DEM vs iCIDR)", _validate_section),
)


def make_paper(out_dir, *, quick=False, progress=True, workers=None, dask=None) -> dict:
    """Every section into ``out_dir`` (a failed section is reported and the others go on:
    ``summary[<section>_error]``); ``COMPLETE`` only when every section was produced."""
    say = Progress.of(progress, "paper")
    out = begin_results(out_dir)
    lines = ["# icidr paper: the figures and tables of Schaeffer et al. (2019) the suite covers",
             "", "Each quantity beside the paper's value, with the tolerance or error it is "
             "judged by.", ""]
    summary = {"rows": []}
    t0 = time.perf_counter()
    case = load_case(packaged_case("fig8_validate"), {"dem.repeats": 2} if quick else {})
    for key, heading, build in SECTIONS:
        lines += [f"## {heading}", ""]
        try:
            summary[key], sec_rows, body = build(out, quick, case, say, workers, dask)
            lines += rows.table(sec_rows) + body
            summary["rows"] += [dict(r.__dict__, section=key) for r in sec_rows]
            if isinstance(summary[key], dict) and summary[key].get("failed"):
                summary[f"{key}_error"] = summary[key]["failed"]
                lines += [f"**Incomplete: {summary[key]['failed']}**", ""]
        except Exception as e:  # report it and go on with the other sections
            summary[f"{key}_error"] = f"{type(e).__name__}: {e}"
            lines += [f"**Not produced: {type(e).__name__}: {e}**", ""]
            say.warn(f"section {key} failed: {type(e).__name__}: {e}")
            if errors.DEBUG:
                traceback.print_exc()
    summary["wall_s"] = time.perf_counter() - t0
    lines += [f"Wall time {summary['wall_s']:.0f} s. Versions: " +
              ", ".join(f"{k} {v}" for k, v in versions().items()), ""]
    write_text_atomic(out / "report.md", "\n".join(lines))
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, default=str))
    complete(out, ["report.md", "summary.json"], "icidr paper",
             problems=[k for k in summary if k.endswith("_error")])
    say(f"report in {out / 'report.md'}")
    return summary
