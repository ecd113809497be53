"""The smoke's and the steadiness checks can fail: synthetic data with known answers."""

import numpy as np

from dem import steady
from dem.outputs import DumpFrame
from dem.smoke import first_frame_mismatch, linearity, smoke_case, steady_profile

H = 10.0


def _frame(rng, u_of_y, w_of_y, n=2000, noise=0.03):
    y = rng.uniform(0, H, n)
    cols = {"y": y, "x": rng.uniform(0, 20, n), "mass": rng.choice([0.5, 0.8, 1.1], n),
            "vx": u_of_y(y) + noise * rng.standard_normal(n),
            "vy": w_of_y(y) + noise * rng.standard_normal(n)}
    return DumpFrame(0, (0.0, 20.0, 0.0, H, 0.0), cols)


def test_linear_profile_passes_and_plug_flow_fails():
    rng = np.random.default_rng(1)
    lin = [_frame(rng, lambda y: y / H, np.zeros_like) for _ in range(40)]
    chi2, p, slope = linearity(*steady_profile(lin, H))
    assert p > 1e-3 and abs(slope * H - 1) < 0.05
    # shear localised at the Lees-Edwards boundary: flat interior
    plug = [_frame(rng, lambda y: 0.5 + 0.0 * y + 0.4 * np.tanh((y - 5) / 0.5) * (
        np.abs(y - 5) > 4), np.zeros_like) for _ in range(40)]
    chi2, p, slope = linearity(*steady_profile(plug, H))
    assert p < 1e-6


def test_first_frame_check_tells_the_field_apart():
    case = smoke_case()
    from icidr.initial import InitialField

    f = InitialField.from_case(case)
    rng = np.random.default_rng(2)
    good = _frame(rng, f.u, f.w)
    bad = _frame(rng, lambda y: y / H, np.zeros_like)  # the field was not imposed
    assert max(first_frame_mismatch(case, good).values()) < 4
    assert max(first_frame_mismatch(case, bad).values()) > 10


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
