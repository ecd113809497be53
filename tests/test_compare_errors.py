"""DEM-vs-continuum error metric: bin averages, zero for identical profiles, known offsets."""

import numpy as np
import pytest

from compare.cg.coarse_grain import match_times
from compare.stats.relative_error import bin_average, relative_errors

H, PHI0 = 30.0, 0.78


def exact_bin_average_of_sine(edges, amp, k):
    a, b = edges[:-1], edges[1:]
    return -amp * (np.cos(k * b) - np.cos(k * a)) / (k * (b - a))


def test_bin_average_is_exact_for_piecewise_linear_and_converges_for_smooth():
    z = np.linspace(0, H, 47)
    edges = np.linspace(0, H, 16)
    f = np.stack([2 + 0.1 * z, -z])
    np.testing.assert_allclose(bin_average(z, f, edges),
                               np.stack([2 + 0.1 * (edges[1:] + edges[:-1]) / 2,
                                         -(edges[1:] + edges[:-1]) / 2]), rtol=1e-13)
    k = 2 * np.pi / H
    errs = []
    for nz in (47, 201, 801):
        zz = np.linspace(0, H, nz)
        errs.append(np.abs(bin_average(zz, np.sin(k * zz), edges)
                           - exact_bin_average_of_sine(edges, 1.0, k)).max())
    assert errs[1] < errs[0] / 10 and errs[2] < 1e-5  # second order in the grid spacing


def continuum_like(nz=201, times=(0.0, 1.0, 2.0)):
    z = np.linspace(0, H, nz)
    k = 2 * np.pi / H
    t = np.array(times)
    decay = np.exp(-t)[:, None]
    return z, t, {"phi": PHI0 + 0.01 * decay * np.sin(k * z),
                  "u": z / H + 0.16 * decay * np.sin(k * z),
                  "w": -0.1 * decay * np.sin(k * z)}


def dem_like(offsets=None, times=(0.0, 1.0, 2.0)):
    edges = np.linspace(0, H, 16)
    zc = (edges[1:] + edges[:-1]) / 2
    k = 2 * np.pi / H
    t = np.array(times)
    decay = np.exp(-t)[:, None]
    s = exact_bin_average_of_sine(edges, 1.0, k)
    f = {"phi": PHI0 + 0.01 * decay * s, "u": zc / H + 0.16 * decay * s, "w": -0.1 * decay * s}
    for name, off in (offsets or {}).items():
        f[name] = f[name] + off
    return zc, t, f


def test_identical_profiles_give_zero_error():
    zc, td, fd = dem_like()
    z, t, fc = continuum_like(nz=2001)
    e = relative_errors(zc, td, fd, z, t, fc, bin_height=2.0, phi0=PHI0)
    for name in ("phi", "u", "w"):
        assert np.all(e.max_err[name] < 1e-6) and np.all(e.rms_err[name] < 1e-6)
    assert e.worst[0] < 1e-6 and not e.missing_times


def test_known_offset_gives_known_error():
    off = {"phi": 0.0078, "u": np.array([[0.02]] * 3), "w": np.r_[0.0, 0.03, 0.0][:, None]}
    zc, td, fd = dem_like(off)
    z, t, fc = continuum_like(nz=2001)
    e = relative_errors(zc, td, fd, z, t, fc, bin_height=2.0, phi0=PHI0, V0=1.0)
    np.testing.assert_allclose(e.max_err["phi"], 0.01, atol=1e-6)  # 0.0078 / phi0
    np.testing.assert_allclose(e.rms_err["phi"], 0.01, atol=1e-6)
    np.testing.assert_allclose(e.max_err["u"], 0.02, atol=1e-6)
    np.testing.assert_allclose(e.max_err["w"], [0, 0.03, 0], atol=1e-6)
    assert e.worst[1] == "w" and e.worst[2] == 1.0 and e.worst[0] == pytest.approx(0.03, abs=1e-6)
    # an offset in one bin only: max sees it, rms is diluted by sqrt(nb)
    zc, td, fd = dem_like()
    fd["u"] = fd["u"].copy()
    fd["u"][:, 3] += 0.05
    e = relative_errors(zc, td, fd, z, t, fc, bin_height=2.0, phi0=PHI0)
    np.testing.assert_allclose(e.max_err["u"], 0.05, atol=1e-6)
    np.testing.assert_allclose(e.rms_err["u"], 0.05 / np.sqrt(15), atol=1e-6)


def test_times_the_continuum_did_not_reach_are_missing_not_extrapolated():
    pairs, missing = match_times([0.0, 1.0, 5.0], [0.0, 1.0, 2.0])
    assert pairs == [(0, 0), (1, 1)] and missing == [5.0]
    zc, td, fd = dem_like(times=(0.0, 1.0, 5.0))
    z, t, fc = continuum_like(times=(0.0, 1.0))
    e = relative_errors(zc, td, fd, z, t, fc, bin_height=2.0, phi0=PHI0)
    assert list(e.t) == [0.0, 1.0] and e.missing_times == [5.0]
