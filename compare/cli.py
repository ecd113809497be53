"""Commands of the comparison part: ``icidr validate``, ``fit``, ``paper`` and ``smoke``."""

from __future__ import annotations

import sys
from pathlib import Path

from icidr.case import CaseError
from icidr.cli import add_case_args, case_from_args


def _float_list(text: str, name: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CaseError(f"{name} {text!r}: expected comma-separated numbers, e.g. "
                        "0.76,0.78,0.80") from None


def _validate(args) -> int:
    from compare.validate import validate

    case = case_from_args(args)
    out = Path(args.out or "icidr_validate")
    try:
        s = validate(case, out, progress=not args.quiet, workers=args.workers,
                     repeats=args.repeats, steady_from=args.steady_from)
    except RuntimeError as e:  # e.g. no DEM repeat finished: one line, not a traceback
        print(f"icidr validate: error: {e}", file=sys.stderr)
        return 1
    print(f"icidr validate: {s['verdict']}\nicidr validate: statistical verdict "
          f"{s['statistical_verdict']} (T = {s['statistic']:.1f}, p = {s['p_value']:.4f}, "
          f"alpha = {s['alpha']:g})\nicidr validate: report in {out / 'report.md'}")
    if args.strict:
        return 0 if s["statistical_verdict"] == "consistent" else 1
    return 0 if s["agrees"] else 1


def _fit(args) -> int:
    from compare.table1 import run_fit

    case = case_from_args(args)
    if args.phi0:
        case = case.replace({"compare.fit_phi0": _float_list(args.phi0, "--phi0")})
    out = Path(args.out or "icidr_fit")
    try:
        s = run_fit(case, out, progress=not args.quiet, workers=args.workers,
                    repeats=args.repeats)
    except RuntimeError as e:  # e.g. too few steady points for the fit
        print(f"icidr fit: error: {e}", file=sys.stderr)
        return 1
    p, e = s["params"], s["errors"]
    print("icidr fit: " + ", ".join(
        (f"{k} = {p[k]:.4f} +- {e[k]:.4f}" if p[k] is not None else f"{k} not constrained") +
        f" (paper {s['paper'][k]})" for k in p))
    print(f"icidr fit: Table 1 in {out / 'table1.md'}, [material] in {out / 'material.toml'}")
    return 0


def _invert(args) -> int:
    from compare.invert import run_invert

    case = case_from_args(args)
    out = Path(args.out or "icidr_validate")
    try:
        s = run_invert(case, out, fit_dir=args.fit, n_boot=args.bootstrap, also=args.also,
                       progress=not args.quiet, workers=args.workers, repeats=args.repeats)
    except RuntimeError as e:
        print(f"icidr invert: error: {e}", file=sys.stderr)
        return 1
    print(f"icidr invert: {s['statistical_verdict']} at the inverted material (T = "
          f"{s['statistic']:.1f}, p = {s['p_value']:.4f}); not constrained: "
          f"{', '.join(s['not_constrained']) or 'none'}\nicidr invert: report in "
          f"{out / 'invert.md'}")
    return 0


def _loop(args) -> int:
    from compare.loop import run_loop

    case = case_from_args(args)
    out = Path(args.out or "icidr_loop")
    try:
        s = run_loop(case, out, progress=not args.quiet, workers=args.workers,
                     repeats=args.repeats)
    except RuntimeError as e:
        print(f"icidr loop: error: {e}", file=sys.stderr)
        return 1
    for lab, st in s["statistics"].items():
        print(f"icidr loop: {lab}: {s['paper_criterion'][lab]}; statistical verdict "
              f"{st['verdict']} (T = {st['statistic']:.1f}, p = {st['p_value']:.4f})")
    print(f"icidr loop: report in {out / 'loop.md'}")
    return 0


def _paper(args) -> int:
    from compare.paper import make_paper

    out = Path(args.out or "icidr_paper")
    make_paper(out, quick=args.quick, progress=not args.quiet, workers=args.workers)
    print(f"icidr paper: report in {out / 'report.md'}")
    return 0


def _beyond(args) -> int:
    from compare.beyond import PARTS, run_beyond

    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    bad = [x for x in parts if x not in PARTS]
    if bad or not parts:
        raise CaseError(f"--parts {args.parts!r}: allowed are {', '.join(PARTS)}")
    out = Path(args.out or "icidr_beyond")
    try:
        run_beyond(out, parts=parts, progress=not args.quiet, workers=args.workers)
    except RuntimeError as e:
        print(f"icidr beyond: error: {e}", file=sys.stderr)
        return 1
    print(f"icidr beyond: report in {out / 'report.md'}")
    return 0


def _map(args) -> int:
    from compare.validation_map import run_map, states

    case = case_from_args(args)
    names = list(states(case))
    only = [x.strip() for x in args.states.split(",") if x.strip()] if args.states else None
    bad = [x for x in only or [] if x not in names]
    if bad:
        raise CaseError(f"--states {args.states!r}: allowed are {', '.join(names)}")
    out = Path(args.out or "icidr_map")
    try:
        run_map(case, out, only=only, steady_from=args.steady_from, progress=not args.quiet,
                workers=args.workers)
    except RuntimeError as e:
        print(f"icidr map: error: {e}", file=sys.stderr)
        return 1
    print(f"icidr map: table in {out / 'map.md'}")
    return 0


def _smoke(args) -> int:
    from compare.smoke import run_smoke

    return run_smoke(args.out)


def _common(p):
    p.add_argument("--workers", type=int, default=None, help="DEM repeats run at once "
                   "(default: cores // dem.ranks)")
    p.add_argument("--repeats", type=int, default=None, help="override dem.repeats")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def register(sub) -> None:
    v = sub.add_parser("validate", help="transient DEM ensemble vs iCIDR (Figure 8): report, "
                       "errors, verdict vs the paper's 2.5 %%")
    add_case_args(v, optional=True, default="fig8_validate")
    v.add_argument("--steady-from", default=None, help="an ensemble directory (e.g. an icidr "
                   "fit's phi0_<phi0>/) whose steady states the repeats start from")
    _common(v)
    v.add_argument("--strict", action="store_true", help="exit code follows the statistical "
                   "verdict (0 only if 'consistent') instead of the paper's 2.5 %% criterion")
    v.set_defaults(func=_validate)
    f = sub.add_parser("fit", help="steady DEM at several phi0 -> fit of mu(I), Phi(I) "
                       "(Table 1, Figure 1, [material] TOML)")
    add_case_args(f)
    f.add_argument("--phi0", default=None, help="comma-separated phi0 list (default: "
                   "compare.fit_phi0 = 0.76..0.80)")
    _common(f)
    f.set_defaults(func=_fit)
    i = sub.add_parser("invert", help="fit the material to the transient DEM with iCIDR as "
                       "forward model (reuses the repeats of `icidr validate --out DIR`)")
    add_case_args(i, optional=True, default="fig8_validate")
    _common(i)
    i.add_argument("--bootstrap", type=int, default=0, metavar="N", help="N refits over "
                   "repeats resampled with replacement (errors beside the jackknife's)")
    i.add_argument("--fit", default=None, metavar="DIR", help="an `icidr fit` output: its "
                   "material is the 'steady fit' column")
    i.add_argument("--also", action="append", default=[], metavar="K=V[,K=V]",
                   help="another material to test, Table 1 with these changes, e.g. a=0.2")
    i.set_defaults(func=_invert)
    lp = sub.add_parser("loop", help="closed loop: steady DEM fit -> fitted [material] -> "
                        "iCIDR -> transient comparison, Table 1 and fitted side by side")
    add_case_args(lp, optional=True, default="fig8_validate")
    _common(lp)
    lp.set_defaults(func=_loop)
    p = sub.add_parser("paper", help="regenerate Figures 1-4, 6-8 and Table 1 in one report")
    p.add_argument("--out", default=None, help="output directory (default icidr_paper)")
    p.add_argument("--quick", action="store_true", help="reduced runs (fewer repeats, "
                   "shorter continuum figures) for a fast look")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_paper)
    b = sub.add_parser("beyond", help="results beyond the paper: precision Figure 8 (phi, "
                       "stresses), the slow phi mode to t = 150")
    b.add_argument("--out", default=None, help="output directory (default icidr_beyond)")
    b.add_argument("--parts", default="precision,slow", help="comma-separated: precision, slow")
    b.add_argument("--workers", type=int, default=None)
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=_beyond)
    m = sub.add_parser("map", help="validation map: the transient comparison at phi0 0.76, "
                       "0.78, 0.80 x two amplitudes and a cell with H = 60")
    add_case_args(m, optional=True, default="fig8_validate")
    m.add_argument("--states", default=None, help="comma-separated subset of the states")
    m.add_argument("--steady-from", default=None, help="an icidr fit directory whose "
                   "phi0_<phi0>/ steady states the H = 30 states start from")
    _common(m)
    m.set_defaults(func=_map)
    s = sub.add_parser("smoke", help="small-N DEM run on 2 MPI ranks; non-zero exit if "
                       "anything is off")
    s.add_argument("--out", default=None, help="keep the run in this directory")
    s.set_defaults(func=_smoke)
