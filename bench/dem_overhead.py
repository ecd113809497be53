"""Driver overhead: throughput of `icidr dem` (run_repeat) vs raw `lmp -in` on the deck it wrote.

    .venv/bin/python bench/dem_overhead.py [--pairs 2] [--steady-time 20]

Same case (fig8_validate, N = 900, 1 rank, all three stages), same deck; the driver adds
writing the deck/run.json, polling nothing (progress off) and collecting series.csv and the
dump frame lists afterwards. Runs alternate driver/raw (order swapped every pair) to share the machine's load; the
figure is throughput ratio = raw wall time / driver wall time (goal >= 0.97).
"""

import argparse
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from icidr.case import load_case, packaged_case  # noqa: E402
from dem.ensemble import run_repeat  # noqa: E402
from dem.lammps_env import launcher  # noqa: E402
import scipy.stats  # noqa: E402,F401  one-time import (~0.9 s) of the steadiness test, not per run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--steady-time", type=float, default=50.0)
    a = ap.parse_args()
    case = load_case(packaged_case("fig8_validate"),
                     {"dem.steady_time": a.steady_time,
                      "dem.steady_window": min(20.0, a.steady_time)})
    tmp = Path(tempfile.mkdtemp(prefix="bench_dem_overhead_"))
    lau = launcher()
    drv, raw = [], []
    print(f"load average before: {os.getloadavg()}")
    def driver(k):
        t0 = time.perf_counter()
        r = run_repeat(case, 0, tmp / f"drv{k}", ranks=1, lau=lau)
        drv.append(time.perf_counter() - t0)
        assert r.ok, r.error
        return r.dir / "in.deck"

    def plain(k, deck):
        w = tmp / f"raw{k}"
        w.mkdir()
        shutil.copy(deck, w / "in.deck")
        t0 = time.perf_counter()
        subprocess.run(lau.command(1) + ["-in", "in.deck", "-screen", "none"], cwd=w,
                       check=True, stdout=subprocess.DEVNULL)
        raw.append(time.perf_counter() - t0)

    deck = driver(-1)  # writes the deck once; not timed
    drv.clear()
    for k in range(a.pairs):  # alternate the order: driver first, then raw first
        if k % 2 == 0:
            driver(k)
            plain(k, deck)
        else:
            plain(k, deck)
            driver(k)
        print(f"pair {k}: driver {drv[-1]:.2f} s, raw lmp -in {raw[-1]:.2f} s")
    ratio = sum(raw) / sum(drv)
    print(f"load average after: {os.getloadavg()}")
    print(f"driver throughput / raw lmp throughput = {ratio:.3f} (goal >= 0.97)")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
