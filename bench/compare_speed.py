"""Speed of the comparison layer (issue 4): prints figures, ratios vs baselines of the same run.

1. Coarse-graining from arrays in memory, one core: particle-frames/s of the slab fields
   ('area' and 'centre') and of the Gaussian kernel, against numpy's own weighted
   histogram of the heights (``np.bincount``: one weighted sum per particle, the floor of
   any binning) -- goal >= 20 M particle-frames/s for the slabs.
2. Reading LAMMPS dumps through MDAnalysis: frames/s and particle-frames/s for a 900-disk
   dump in the driver's format, against ``np.loadtxt`` of the same text.
3. Share of a ``validate`` run spent in analysis vs LAMMPS (goal: analysis < 10 %): read
   from ``summary.json`` of a validate output (``--validate-dir``), or a tiny validate run.

    OMP_NUM_THREADS=1 .venv/bin/python bench/compare_speed.py [--validate-dir DIR]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from compare.cg.coarse_grain import bin_fields  # noqa: E402
from compare.cg.dump_reader import read_dump  # noqa: E402
from compare.cg.frames import Frame  # noqa: E402
from compare.cg.kernel import kernel_fields  # noqa: E402


def best_of(fn, repeat=5):
    """Best CPU time of this process (time.process_time): on a shared machine, time slices
    given to other processes do not count (cache and memory contention still do)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.process_time()
        fn()
        times.append(time.process_time() - t)
    return min(times)


def synthetic(n=900, nf=400, H=30.0, L=38.5, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.choice([0.8, 0.9, 1.0, 1.1, 1.2], size=n)
    y = rng.uniform(0, H, (nf, n))
    r = np.broadcast_to(d / 2, (nf, n)).copy()
    return Frame(y=y, vx=y / H + 0.02 * rng.normal(size=y.shape),
                 vy=0.02 * rng.normal(size=y.shape), radius=r, mass=np.pi * r * r,
                 stress=rng.normal(size=(nf, n, 3)), lx=L, ly=H,
                 time=np.arange(nf, dtype=float)).stacked()


def write_dump(path, n=900, nf=50, H=30.0, L=38.5, seed=1):
    """A dump in the exact text format LAMMPS writes (driver's columns, triclinic box)."""
    rng = np.random.default_rng(seed)
    ids = np.arange(1, n + 1)
    with open(path, "w") as f:
        for k in range(nf):
            xy = 0.1 * k
            f.write(f"ITEM: TIMESTEP\n{1000 * k}\nITEM: NUMBER OF ATOMS\n{n}\n"
                    "ITEM: BOX BOUNDS xy xz yz pp pp pp\n"
                    f"{min(0.0, xy):.16e} {L + max(0.0, xy):.16e} {xy:.16e}\n"
                    f"{0.0:.16e} {H:.16e} {0.0:.16e}\n{-0.5:.16e} {0.5:.16e} {0.0:.16e}\n"
                    "ITEM: ATOMS id type radius mass x y vx vy omegaz c_stress[1] "
                    "c_stress[2] c_stress[4]\n")
            a = np.column_stack([ids, np.ones(n), rng.choice([0.4, 0.5, 0.6], n),
                                 np.full(n, 0.785), rng.uniform(0, L, n), rng.uniform(0, H, n),
                                 rng.normal(size=(n, 6))])
            np.savetxt(f, a, fmt=["%d", "%d"] + ["%.10g"] * 10)
    return nf, n


def bench_arrays():
    f = synthetic()
    pf = f.n_frames * f.n_particles
    base = best_of(lambda: np.bincount(
        np.minimum((f.y / 2.0).astype(np.int64), 14).ravel(), f.mass.ravel(), minlength=15))
    print(f"[1] coarse-graining from arrays ({f.n_particles} disks x {f.n_frames} frames, "
          "one core)")
    print(f"    baseline np.bincount (one weighted sum): {pf / base / 1e6:8.1f} M "
          "particle-frames/s")
    for label, fn in (("slabs, phi by area   ", lambda: bin_fields(f, 2.0, "area")),
                      ("slabs, phi by centre ", lambda: bin_fields(f, 2.0, "centre")),
                      ("Gaussian kernel w=1, 60 points",
                       lambda: kernel_fields(f, 60, 1.0, "gaussian"))):
        t = best_of(fn, 3)
        print(f"    {label}: {pf / t / 1e6:8.1f} M particle-frames/s  "
              f"({t / base:.1f} x the baseline's time)")


def bench_dump():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.dump"
        nf, n = write_dump(path)
        t = best_of(lambda: read_dump(path), 2)
        text = path.read_text()

        def loadtxt():
            lines = text.split("\n")
            for k in range(nf):
                np.loadtxt(io.StringIO("\n".join(lines[k * (n + 9) + 9:(k + 1) * (n + 9)])))

        tb = best_of(loadtxt, 2)
        frames = read_dump(path)
        tc = best_of(lambda: bin_fields(frames), 3)
        print(f"[2] reading a {n}-disk dump ({nf} frames) through MDAnalysis")
        print(f"    MDAnalysis: {nf / t:8.1f} frames/s ({n * nf / t / 1e6:.2f} M "
              f"particle-frames/s); np.loadtxt of the same text: {nf / tb:8.1f} frames/s "
              f"(MDAnalysis takes {t / tb:.1f} x as long)")
        print(f"    coarse-graining those frames afterwards: {100 * tc / t:.1f} % of the "
              "reading time")


def bench_validate(vdir: Path | None):
    if vdir is None:
        tmp = tempfile.mkdtemp(prefix="icidr_bench_validate_")
        vdir = Path(tmp)
        cmd = [sys.executable, "-m", "icidr.cli", "validate", "--out", str(vdir), "--quiet",
               "--set", "dem.n_particles=250", "--set", "cell.H=10.0",
               "--set", "dem.steady_time=10.0", "--set", "dem.steady_window=5.0",
               "--set", "dem.prepare_time=3.0", "--set", "continuum.t_end=2.0",
               "--set", "continuum.output_times=[0.0, 0.5, 1.0, 2.0]",
               "--set", "dem.repeats=2", "--set", "compare.validate_nz=[21, 41]"]
        subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
    s = json.loads((vdir / "summary.json").read_text())
    tm = dict(s["timings_s"])
    if s.get("lammps_wall_s_as_run"):  # DEM reused in this invocation: its time as run
        tm["DEM (LAMMPS)"] = max(tm.get("DEM (LAMMPS)", 0.0), s["lammps_wall_s_as_run"])
    tot = sum(tm.values())
    ana = tm.get("analysis (coarse-graining, errors)", 0.0)
    lmp = tm.get("DEM (LAMMPS)", 0.0)
    print(f"[3] validate run in {vdir} ({s.get('repeats_ok')} repeats): total {tot:.1f} s")
    for k, v in tm.items():
        print(f"    {k:36s} {v:8.2f} s  {100 * v / tot:5.1f} %")
    print(f"    analysis / LAMMPS = {ana / lmp if lmp else float('nan'):.4f}; analysis share "
          f"{100 * ana / tot:.2f} % (goal < 10 %)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--validate-dir", type=Path, default=None,
                    help="output directory of a finished `icidr validate` run")
    a = ap.parse_args()
    bench_arrays()
    bench_dump()
    bench_validate(a.validate_dir)


if __name__ == "__main__":
    main()
