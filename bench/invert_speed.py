"""Speed of `icidr invert` on the Figure 8 repeats: wall and CPU time, iCIDR solves.

    python bench/invert_speed.py --out runs/fig8 [--bootstrap 50]

Needs the DEM repeats of `icidr validate --out DIR` (reused, never rerun). Prints the
inversion with Fisher/jackknife errors, then with --bootstrap N refits, each as a ratio to
one iCIDR solve of the case measured in the same run (the baseline; it gets faster with
issue 9's integrator, and so does the inversion).
"""

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/fig8", help="validate output with dem/ repeats")
    ap.add_argument("--bootstrap", type=int, default=50)
    a = ap.parse_args()
    from compare.jobs.invert import run_invert, transient_data
    from compare.stats.forward import ForwardModel
    from icidr.case import load_case, packaged_case

    case = load_case(packaged_case("fig8_validate"))
    data = transient_data(case, a.out, progress=False)
    fm = ForwardModel(case, data)
    c0 = time.process_time()
    fm(fm.theta())
    one = time.process_time() - c0
    print(f"baseline: one iCIDR solve (nz = {fm.case.continuum.nz}, t_end = "
          f"{fm.case.continuum.t_end:g}): {one:.2f} s CPU")
    for n_boot in (0, a.bootstrap):
        w0, c0 = time.perf_counter(), time.process_time()
        s = run_invert(case, a.out, n_boot=n_boot, progress=False).summary
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        label = "invert (Fisher + jackknife errors)" if not n_boot else \
            f"invert --bootstrap {n_boot}"
        print(f"{label}: wall {wall:.1f} s, CPU {cpu:.1f} s = {cpu / one:.0f} solves' worth; "
              f"{s['n_solves_total']} iCIDR solves ({s['n_solves_fit']} for the fit, "
              f"{s['iterations']} Gauss-Newton iterations)")


if __name__ == "__main__":
    main()
