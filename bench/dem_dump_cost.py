"""What the extra transient frames of ``dem.transient_dump_interval`` cost.

    .venv/bin/python bench/dem_dump_cost.py [--pairs 3] [--t-end 4] [--interval 0.1]

One repeat of fig8_validate (N = 900, 1 rank): prepare + a short steady stage once, then the
transient stage (to --t-end, Figure 8's output times up to it) rerun from the same steady
restart alternately without extra frames and with frames every --interval (the order
alternating, to share the machine's load). Prints the LAMMPS wall time of each
transient (run.json), the ratio dense/base, the cost per extra frame against the cost of
the contacts per unit time, the dump size per frame, the coarse-graining time per frame,
and what 41 frames on [0, 20] (interval 0.5) cost relative to the default transient.
"""

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from icidr.case import load_case, packaged_case  # noqa: E402
from dem.ensemble import run_repeat  # noqa: E402
from dem.lammps_env import launcher  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--interval", type=float, default=0.1)
    a = ap.parse_args()
    times = [t for t in (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0) if t <= a.t_end]
    base = load_case(packaged_case("fig8_validate"),
                     {"dem.steady_time": 5.0, "dem.steady_window": 2.0,
                      "continuum.t_end": a.t_end, "continuum.output_times": times})
    dense = base.replace({"dem.transient_dump_interval": a.interval})
    out = Path(tempfile.mkdtemp(prefix="bench_dump_cost_"))
    lau = launcher()
    print(f"load average before: {os.getloadavg()}")
    r = run_repeat(base, 0, out, ranks=1, lau=lau)  # prepare + steady + base transient
    assert r.ok, r.error
    wall = {"base": [], "dense": []}
    frames, size, cg = {}, {}, {}
    for k in range(2 * a.pairs):  # dense, base, dense, ...: each run differs from the last,
        for name in (("dense", "base")[k % 2],):  # so every one reruns the transient
            case = base if name == "base" else dense
            r = run_repeat(case, 0, out, ranks=1, lau=lau)
            assert r.ok, r.error
            meta = json.loads((r.dir / "run.json").read_text())
            wall[name].append(float(meta["wall_seconds"]["transient"]))
            dump = r.dir / "transient.dump"
            from compare.cg.ensemble_profiles import repeat_frames
            from compare.cg.coarse_grain import bin_fields

            t0 = time.perf_counter()
            fr = repeat_frames(r.dir)
            bin_fields(fr, bin_height=2.0)
            cg[name] = time.perf_counter() - t0
            frames[name] = fr.n_frames
            size[name] = dump.stat().st_size
    print(f"load average after:  {os.getloadavg()}")
    wb, wd = np.mean(wall["base"]), np.mean(wall["dense"])
    sb = np.std(wall["base"], ddof=1) if a.pairs > 1 else float("nan")
    sd = np.std(wall["dense"], ddof=1) if a.pairs > 1 else float("nan")
    extra = frames["dense"] - frames["base"]
    per_frame = (wd - wb) / extra
    per_unit_time = wb / a.t_end  # LAMMPS seconds per time unit with the base frames
    print(f"transient to t = {a.t_end:g}: base {frames['base']} frames {wb:.2f} s "
          f"(sd {sb:.2f}), dense {frames['dense']} frames {wd:.2f} s (sd {sd:.2f})")
    print(f"ratio dense/base = {wd / wb:.4f}  ({extra} extra frames)")
    print(f"per extra frame: {per_frame * 1e3:.1f} ms LAMMPS "
          f"= {per_frame / per_unit_time * 100:.2f} % of one time unit of contacts; dump "
          f"{(size['dense'] - size['base']) / extra / 1e3:.0f} kB/frame; coarse-graining "
          f"{(cg['dense'] - cg['base']) / extra * 1e3:.1f} ms/frame")
    # Figure 8: transient to 20 with 8 output frames vs 41 frames (interval 0.5)
    t20 = per_unit_time * 20
    print(f"41 frames on [0, 20] (interval 0.5, 33 extra): ratio "
          f"{(t20 + 33 * per_frame) / t20:.4f} of the default transient "
          f"(estimated from the per-frame cost)")


if __name__ == "__main__":
    main()
