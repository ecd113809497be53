"""The smoke's series checks and the steadiness checks can fail: synthetic data with known answers.

The checks on the frames (linear mean u, [initial] field, atom count, per-atom stress) are
compare's: tests/test_compare_smoke.py.
"""

import numpy as np

from dem import outputs, steady
from dem.smoke import series_problems


def test_series_check_finds_non_finite_values_and_negative_shear_stress(tmp_path):
    def rows(tau, p=1.0):
        return [{"t": 0.1 * k, "pressure": p, "shear_stress": tau, "kinetic_energy": 0.5,
                 "stage": "steady", "step": k, "ke_total": 1.0, "ke_rot": 0.1, "mu": tau / p,
                 "I": 0.1, "pxx": p, "pyy": p, "pxy": -tau} for k in range(10)]

    outputs.write_series_csv(tmp_path / "series.csv", rows(0.3))
    assert series_problems(tmp_path) == []
    bad = rows(-0.3)
    bad[4]["pressure"] = float("nan")
    outputs.write_series_csv(tmp_path / "series.csv", bad)
    problems = series_problems(tmp_path)
    assert any("non-finite pressure" in p for p in problems)
    assert any("shear stress" in p and "not > 0" in p for p in problems)


def test_plateau_verdict():
    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.1)
    flat = {q: 1.0 + 0.1 * rng.standard_normal(t.size) for q in steady.QUANTITIES}
    assert steady.judge(t, flat, 20.0).steady
    ramp = dict(flat, kinetic_energy=flat["kinetic_energy"] + 0.02 * t)
    v = steady.judge(t, ramp, 20.0)
    assert not v.steady and "kinetic_energy" in v.reason
    neg = dict(flat, shear_stress=-flat["shear_stress"])
    assert not steady.judge(t, neg, 20.0).steady
