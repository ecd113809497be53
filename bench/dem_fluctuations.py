"""Keeping vs dropping the velocity fluctuations at the velocity replacement (dem.keep_fluctuations).

    .venv/bin/python bench/dem_fluctuations.py [--repeats 2]

For each repeat of the fig8 case (N = 900) the steady state is computed once and the
transient is run twice from the same steady.restart: keep (default) and drop. Printed per
output time (ensemble means): the rms deviation over centre bins (2d) of the mean u and w
between the two runs, the granular temperature Tg about the binned mean velocity (from the
frames; per degree of freedom) and the pressure of series.csv (row nearest t, >= 0.05; its
kinetic part is about u = V0 y/H, see dem/outputs.py).
"""

import argparse
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from icidr.case import load_case, packaged_case  # noqa: E402
from compare.cg.coarse_grain import bin_fields  # noqa: E402
from compare.cg.dump_reader import read_dump  # noqa: E402
from dem import outputs, run_ensemble  # noqa: E402
from dem.ensemble import run_repeat  # noqa: E402
from icidr.initial import InitialField  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    case = load_case(packaged_case("fig8_validate"))
    N = case.dem.n_particles
    tmp = Path(tempfile.mkdtemp(prefix="bench_dem_fluct_"))
    base = run_ensemble(case, tmp / "keep", repeats=a.repeats, progress=False)
    drop_case = case.replace({"dem.keep_fluctuations": False})
    for r in base.repeats:
        d = tmp / "drop" / r.dir.name
        d.mkdir(parents=True)
        for f in ("prepare.restart", "steady.restart"):
            shutil.copy(r.dir / f, d / f)
        rr = run_repeat(drop_case, r.index, tmp / "drop", stages=("transient",))
        assert rr.ok, rr.error
    field = InitialField.from_case(case)
    res = {}
    for mode in ("keep", "drop"):
        prof, ser = [], []
        for k in range(a.repeats):
            d = tmp / mode / f"repeat_{k:03d}"
            p = bin_fields(read_dump(d / "transient.dump"), bin_height=2.0, method="centre")
            # granular temperature about the binned mean (mass-weighted, per dof): the
            # kinetic stress is -rho x (velocity variance)
            var = -(p.sigma_kinetic[..., 0] + p.sigma_kinetic[..., 1]) / p.rho
            Tg = np.mean(var, axis=1) / 2
            prof.append(np.stack([p.u, p.w, np.broadcast_to(Tg[:, None], p.u.shape)], axis=1))
            zc = p.z
            ser.append(outputs.read_series_csv(d / "series.csv"))
        res[mode] = (np.mean(prof, 0), ser)
    times = case.output_times
    print(f"N = {N}, {a.repeats} repeats; rms over bins of mean(keep) - mean(drop) and of "
          "each vs the [initial] field at t = 0")
    print(" t     |du| keep-drop  |dw| keep-drop   Tg keep    Tg drop    p keep    p drop")
    for i, t in enumerate(times):
        du = np.sqrt(np.mean((res["keep"][0][i, 0] - res["drop"][0][i, 0]) ** 2))
        dw = np.sqrt(np.mean((res["keep"][0][i, 1] - res["drop"][0][i, 1]) ** 2))
        row = [f"{t:5.2f}", f"{du:12.4f}", f"{dw:14.4f}",
               f"{res['keep'][0][i, 2, 0]:9.5f}", f"{res['drop'][0][i, 2, 0]:9.5f}"]
        for mode in ("keep", "drop"):
            vals = []
            for s in res[mode][1]:
                tr = s["stage"] == "transient"
                vals.append(s["pressure"][tr][np.argmin(np.abs(s["t"][tr] - max(t, 0.05)))])
            row.append(f"{np.mean(vals):9.5f}")
        print("  ".join(row))
    for mode in ("keep", "drop"):
        e = [np.sqrt(np.mean((res[mode][0][0, 0] - field.u(zc)) ** 2)),
             np.sqrt(np.mean((res[mode][0][0, 1] - field.w(zc)) ** 2))]
        print(f"{mode}: t = 0 bin means vs field at bin centres, rms (u, w) = "
              f"({e[0]:.4f}, {e[1]:.4f}) (field averaged over particles, not centres)")
    print(f"outputs in {tmp}")


if __name__ == "__main__":
    main()
