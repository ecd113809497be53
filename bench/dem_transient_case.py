"""Wall time of full repeats of the paper's transient case (fig. 8) at the paper's size.

    .venv/bin/python bench/dem_transient_case.py [--repeats 10] [--out DIR]

One repeat = prepare + steady shear (dem.steady_time) + transient to t = 20 at N = 900,
H = 30, phi0 = 0.78 (inputs/fig8_validate.toml). Prints the wall time per stage, the
steadiness verdict (dem/steady.py), steady mu and I against Table 1 (mu(I) (2.10) at the
measured I; I predicted by Phi(I) = phi0 (2.11)), and, with --repeats 10, the wall time of
the 10-repeat ensemble on the cores available (the main job of `icidr validate`).
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from icidr.case import load_case, packaged_case  # noqa: E402
from dem import outputs, run_ensemble  # noqa: E402
from dem.ensemble import default_workers  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    case = load_case(packaged_case("fig8_validate"))
    out = Path(a.out or tempfile.mkdtemp(prefix="bench_dem_"))
    print(f"load average before: {os.getloadavg()}")
    t0 = time.time()
    res = run_ensemble(case, out, repeats=a.repeats, progress=a.repeats > 1)
    wall = time.time() - t0
    print(f"load average after:  {os.getloadavg()}")
    m = case.material
    for r in res.repeats:
        if not r.ok:
            print(f"{r.dir.name}: FAILED {r.error}")
            continue
        import json
        meta = json.loads((r.dir / "run.json").read_text())
        s = outputs.read_series_csv(r.dir / "series.csv")
        st = (s["stage"] == "steady") & (s["t"] >= case.dem.steady_time - case.dem.steady_window)
        I, mu, p = (float(np.mean(s[k][st])) for k in ("I", "mu", "pressure"))
        mu_tab = m.mu_s + (m.mu_d - m.mu_s) / (m.I0 / I + 1)
        I_pred = (m.phi_c - case.cell.phi0) / m.a
        # when did the steady stage reach its plateau? first time the 2-unit running mean of
        # the kinetic energy is within 10 % of the window mean
        ss = s["stage"] == "steady"
        t, ke = s["t"][ss], s["kinetic_energy"][ss]
        k = max(1, int(round(2.0 / (t[1] - t[0]))))
        run = np.convolve(ke, np.ones(k) / k, mode="valid")
        ke_w = ke[t >= case.dem.steady_time - case.dem.steady_window].mean()
        t_plateau = t[k - 1:][np.argmax(np.abs(run / ke_w - 1) < 0.1)]
        print(f"{r.dir.name}: wall {meta['wall_seconds']} s; steady verdict "
              f"{meta['steady']['steady']} (p {meta['steady']['p_drift']}); KE plateau by "
              f"t = {t_plateau:.1f}; p = {p:.4f}, mu = {mu:.3f} (Table 1 mu(I) = {mu_tab:.3f}),"
              f" I = {I:.3f} (Phi(I) = phi0 gives {I_pred:.3f})")
    print(f"{a.repeats} repeat(s), N = {case.dem.n_particles}, {default_workers(1)} at a time: "
          f"wall {wall:.1f} s ({wall / a.repeats:.1f} s per repeat)")
    if a.repeats == 1:
        w = default_workers(1)
        print(f"estimate for 10 repeats on {w} cores: {wall * np.ceil(10 / w):.0f} s "
              "(measured on this machine's current load)")


if __name__ == "__main__":
    main()
