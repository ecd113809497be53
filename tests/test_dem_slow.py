"""The paper's DEM cell (N = 900, H = 30, phi0 = 0.78) in full: slow (about a minute)."""

import json

import numpy as np
import pytest

from compare.cg.coarse_grain import bin_fields
from compare.cg.ensemble_profiles import repeat_frames
from compare.jobs.chain_check import check_chain
from dem import outputs, run_ensemble
from dem.smoke import series_problems
from icidr.case import load_case, packaged_case

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_repeat(tmp_path_factory):
    # a long steady window: the slowest shear mode of the H = 30 cell decays in ~H^2/(4 pi^2 nu)
    # ~ 7 time units, so "linear within noise" needs blocks much longer than that
    case = load_case(packaged_case("fig8_validate"),
                     {"dem.steady_time": 150.0, "dem.steady_window": 120.0})
    res = run_ensemble(case, tmp_path_factory.mktemp("paper"), repeats=1, progress=False)
    assert res.ok, res.repeats[0].error
    return case, res.repeats[0].dir


def test_steady_state_matches_table1(paper_repeat):
    """Steady mu and I of the default case against Table 1's mu(I) (2.10) and Phi(I) (2.11)."""
    case, rdir = paper_repeat
    assert check_chain(rdir.parent, case) == []
    assert series_problems(rdir) == []
    meta = json.loads((rdir / "run.json").read_text())
    assert meta["steady"]["steady"], meta["steady"]
    s = outputs.read_series_csv(rdir / "series.csv")
    w = (s["stage"] == "steady") & (s["t"] >= case.dem.steady_time - case.dem.steady_window)
    I, mu = np.mean(s["I"][w]), np.mean(s["mu"][w])
    m = case.material
    assert I == pytest.approx((m.phi_c - case.cell.phi0) / m.a, abs=0.015)  # 0.118
    assert mu == pytest.approx(m.mu_s + (m.mu_d - m.mu_s) / (m.I0 / I + 1), rel=0.1)
    assert 1e4 / np.mean(s["pressure"][w]) > 1e4  # kn/p > 1e4: rigid regime (app. C)


def test_transient_decays_back_to_steady_shear(paper_repeat):
    """From (5.7) the mean w relaxes within ~2 time units, the mean u far more slowly.

    The u perturbation sits where the shear rate is low (u_z = (1 + 2 pi a cos)/H vanishes
    at the troughs for a-hat = 0.16), and the Bagnold viscosity ~ shear rate is small there,
    so its decay is slow: iCIDR (continuum solve of the same case) keeps about half of the
    rms deviation at t = 20, w drops below a fifth by t = 2.
    """
    case, rdir = paper_repeat
    prof = bin_fields(repeat_frames(rdir, "transient"), bin_height=2.0, method="centre")
    times = [t for _, t in json.loads((rdir / "run.json").read_text())["dumps"]["transient"]]
    H = case.cell.H
    du, dw = [], []
    for u, w in zip(prof.u, prof.w):
        d = u - prof.z / H
        du.append(np.sqrt(np.mean((d - d.mean()) ** 2)))
        dw.append(np.sqrt(np.mean(w ** 2)))
    assert du[0] == pytest.approx(0.16 / np.sqrt(2), rel=0.05)
    assert dw[0] == pytest.approx(0.1 / np.sqrt(2), rel=0.05)
    i2 = times.index(min(times, key=lambda t: abs(t - 2.0)))
    assert dw[i2] < 0.2 * dw[0]
    assert 0.25 * du[0] < du[-1] < 0.75 * du[0]
