"""Cost and precision of `icidr fit` (issue: DEM measurements, benchmark).

    .venv/bin/python bench/fit_cost.py --fit DIR [--extended DIR] [--out SCRATCH]

1. CPU time of one steady repeat (N = 900, phi0 = 0.78, stages prepare + steady) under the
   protocol-1 schedule (steady_time 50, window 20) and today's (dem.steady_time,
   dem.steady_window defaults), measured here in the same run (LAMMPS child CPU time): the
   ratio is the fit's cost ratio at the same number of repeats and phi0.
2. From finished `icidr fit` directories: the largest standard error of mu over the points,
   and the relative standard errors of mu_s, mu_d, I0 (free fit; "not constrained" where
   the profile interval is open), and the LAMMPS CPU time of all their repeats (from the
   logs: loop time x % CPU use).
"""

import argparse
import json
import os
import resource
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from dem import run_ensemble  # noqa: E402
from icidr.case import load_case, packaged_case  # noqa: E402


def child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cpu_of(case, out: Path) -> float:
    t = child_cpu()
    res = run_ensemble(case, out, stages=("prepare", "steady"), repeats=1, workers=1,
                       progress=False)
    assert res.ok, res.failed[0].error
    return child_cpu() - t


def lammps_cpu_seconds(root: Path) -> float:
    """CPU seconds LAMMPS reports in the log.lammps files under ``root``: each run's
    'Loop time of T on P procs' times its '% CPU use' times P."""
    total = 0.0
    for log in Path(root).rglob("log.lammps"):
        loop = None
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("Loop time of"):
                w = line.split()
                loop = float(w[3]) * int(w[5])
            elif loop is not None and "% CPU use" in line:
                total += loop * float(line.split("%")[0]) / 100
                loop = None
    return total


def precision(fit_dir: Path) -> None:
    s = json.loads((fit_dir / "summary.json").read_text())
    smu = max(p["smu"] for p in s["points"])
    f = s["mu_fit"]
    parts = []
    for k in ("mu_s", "mu_d", "I0"):
        v, e = f["params"][k], f["errors"][k]
        parts.append(f"{k} not constrained" if v is None else
                     f"{k} = {v:.4f} ± {e:.4f} ({100 * e / abs(v):.1f} %)")
    cpu = sum(lammps_cpu_seconds((fit_dir / f"phi0_{p['phi0']:.4f}").resolve())
              for p in s["points"])
    print(f"{fit_dir}: {len(s['points'])} phi0, max SE(mu) = {smu:.4f}; " + ", ".join(parts) +
          f"; LAMMPS CPU time of all its repeats {cpu / 60:.1f} CPU-minutes")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fit", default=None)
    ap.add_argument("--extended", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--skip-repeats", action="store_true", help="only the fit directories")
    a = ap.parse_args()
    if a.skip_repeats:
        for d in (a.fit, a.extended):
            if d:
                precision(Path(d))
        return
    out = Path(a.out or tempfile.mkdtemp(prefix="bench_fit_"))
    base = load_case(packaged_case("fig8_validate"))
    old = base.replace({"dem.steady_time": 50.0, "dem.steady_window": 20.0})
    c_old = cpu_of(old, out / "protocol1")
    c_new = cpu_of(base, out / "today")
    print(f"one steady repeat: protocol-1 schedule {c_old:.1f} CPU s, today "
          f"({base.dem.steady_time:g}/{base.dem.steady_window:g}) {c_new:.1f} CPU s: "
          f"ratio {c_new / c_old:.2f} (target <= 1.5)")
    for d in (a.fit, a.extended):
        if d:
            precision(Path(d))


if __name__ == "__main__":
    main()
