"""Is the steady rheology the material's, not the numerics'? (issue: DEM measurements, item 6)

    .venv/bin/python bench/dem_numerics.py --out DIR [--phi0 0.78,0.80] [--reference FITDIR]

At each phi0, steady DEM of the fig8_validate case (stages prepare, steady) against three
variants that must not change the rheology:

* ``kn x 10``: kn = 1e5, dt / sqrt(10) (the contact time scales as kn^-1/2), eta_n x sqrt(10)
  (the same restitution coefficient e = 0.90);
* ``N x 4``: 3600 disks at the same H (a 4x wider cell);
* ``dt / 2``.

Each is measured by :mod:`compare.stats.rheometry` (the same path as ``icidr fit``) and compared
with the default: the difference of mu and of I in units of their combined standard error.
The default runs are taken from ``--reference`` (an ``icidr fit`` directory with
``phi0_<phi0>/``) when given, otherwise run here. Resumable (finished repeats are reused).
Prints the table and writes ``DIR/numerics.md``.
"""

import argparse
import os
import resource
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from compare.stats import rheometry  # noqa: E402
from dem import run_ensemble  # noqa: E402
from icidr.case import load_case, packaged_case  # noqa: E402
from icidr.provenance import write_text_atomic  # noqa: E402

VARIANTS = {
    "default": ({}, 10),
    "kn x 10": ({"dem.kn": 1e5, "dem.dt": 3e-4 / np.sqrt(10), "dem.eta_n": 4.2 * np.sqrt(10)},
                5),
    "N x 4": ({"dem.n_particles": 3600}, 4),
    "dt / 2": ({"dem.dt": 1.5e-4}, 5),
}


def child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--phi0", default="0.78,0.80")
    ap.add_argument("--reference", default=None, help="icidr fit directory of the defaults")
    ap.add_argument("--workers", type=int, default=None)
    a = ap.parse_args()
    base = load_case(packaged_case("fig8_validate"))
    out = Path(a.out)
    rows = ["| phi0 | variant | repeats | mu | I | (mu - default)/SE | (I - default)/SE | "
            "CPU s |", "|---|---|---|---|---|---|---|---|"]
    for phi0 in (float(x) for x in a.phi0.split(",")):
        ref = None
        for name, (over, n) in VARIANTS.items():
            case = base.replace({"cell.phi0": phi0, **over})
            sub = (Path(a.reference) if name == "default" and a.reference else
                   out / name.replace(" ", "").replace("/", "_")) / f"phi0_{phi0:.4f}"
            cpu = child_cpu()
            res = run_ensemble(case, sub, stages=("prepare", "steady"), repeats=n,
                               workers=a.workers, progress=False)
            cpu = child_cpu() - cpu
            reps = [rheometry.read_repeat(r.dir, case) for r in res.repeats if r.ok]
            m = rheometry.measure(phi0, reps, case)
            if name == "default":
                ref = m
                dmu = dI = ""
            else:
                dmu = f"{(m.mu - ref.mu) / np.hypot(m.smu, ref.smu):+.1f}"
                dI = f"{(m.I - ref.I) / np.hypot(m.sI, ref.sI):+.1f}"
            rows.append(f"| {phi0:g} | {name} | {len(reps)} | {m.mu:.4f} ± {m.smu:.4f} | "
                        f"{m.I:.4f} ± {m.sI:.4f} | {dmu} | {dI} | {cpu:.0f} |")
            print(rows[-1], flush=True)
    text = "\n".join(rows) + "\n"
    write_text_atomic(out / "numerics.md", text)
    print(text, file=sys.stderr)


if __name__ == "__main__":
    main()
