"""Parallel speed-up: 2 MPI ranks vs 1 on a cell of N >= 3600 disks (goal >= 1.6x).

    .venv/bin/python bench/dem_ranks.py [--n 3600] [--steady-time 10]

The fig8 case scaled to N disks at the same H = 30 and phi0 = 0.78 (the cell gets longer),
prepare + steady shear. The figure is the ratio of LAMMPS' own timesteps/s of the steady
run ("Performance:" line of log.lammps), 2 ranks over 1, measured back to back; the load
average is printed because other processes on the machine spoil it.
"""

import argparse
import os
import re
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from icidr.case import load_case, packaged_case  # noqa: E402
from dem.ensemble import run_repeat  # noqa: E402


def steps_per_second(log: Path) -> float:
    perf = re.findall(r"Performance: .*?([0-9.]+) timesteps/s", log.read_text())
    # runs: prepare (2), steady before window, steady window -> the two steady runs
    return sum(map(float, perf[2:4])) / 2


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=3600)
    ap.add_argument("--steady-time", type=float, default=10.0)
    a = ap.parse_args()
    case = load_case(packaged_case("fig8_validate"),
                     {"dem.n_particles": a.n, "dem.steady_time": a.steady_time,
                      "dem.steady_window": a.steady_time / 2, "dem.prepare_time": 2.0})
    tmp = Path(tempfile.mkdtemp(prefix="bench_dem_ranks_"))
    rate = {}
    for ranks in (1, 2):
        print(f"load average before {ranks} rank(s): {os.getloadavg()}")
        r = run_repeat(case, 0, tmp / f"r{ranks}", stages=("prepare", "steady"), ranks=ranks)
        assert r.ok, r.error
        rate[ranks] = steps_per_second(r.dir / "log.lammps")
        print(f"{ranks} rank(s): {rate[ranks]:.0f} timesteps/s = "
              f"{rate[ranks] * a.n / 1e6:.1f} M atom-steps/s")
    print(f"load average after: {os.getloadavg()}")
    print(f"speed-up 2 ranks / 1 rank at N = {a.n}: {rate[2] / rate[1]:.2f}x (goal >= 1.6x)")


if __name__ == "__main__":
    main()
