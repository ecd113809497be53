"""The extension points of continuum/: trackers, the grid interface, the wall conditions."""

import numpy as np
import pytest

from continuum import solve
from continuum.grid import GRIDS, Walls
from continuum.io import read_profiles, write_profiles
from continuum.model import ShearCellModel
from continuum.trackers import Diagnostics, Tracker
from icidr.case import load_case


def small(*extra):
    return load_case(None, ["continuum.nz=41", "continuum.t_end=2.0", "continuum.n_outputs=5",
                            *extra])


def test_a_new_diagnostic_is_a_new_tracker(tmp_path):
    """A Diagnostics tracker's series lands in Solution.diagnostics and in profiles.nc; the
    default diagnostics are unchanged by it. The test diagnostic, the trapezoid integral of u
    over the cell, is exact (1/2 of H) on the linear profile of t = 0 of IC (5.7) plus a full
    sine period, whose trapezoid integral vanishes."""
    case = small()

    def u_mean(model, y):
        _, u, _ = model.unpack(y)
        return {"u_integral": float(model.grid.weights @ u)}

    sol = solve(case, trackers=[Diagnostics(u_mean, ["u_integral"])])
    ref = solve(case)
    assert sol.diagnostics["u_integral"].shape == sol.t.shape
    assert sol.diagnostics["u_integral"][0] == pytest.approx(case.cell.H / 2, rel=1e-12)
    for k, v in ref.diagnostics.items():
        assert np.array_equal(sol.diagnostics[k], v)
    write_profiles(sol, tmp_path / "p.nc")
    back = read_profiles(tmp_path / "p.nc")
    assert np.array_equal(back.diagnostics["u_integral"], sol.diagnostics["u_integral"])


def test_a_tracker_can_stop_a_run():
    class StopAt(Tracker):
        def handle(self, run, t, y, failure):
            return t >= 1.0

    sol = solve(small(), trackers=[StopAt()])
    assert list(sol.t) == [0.0, 0.5, 1.0] and sol.t_end == pytest.approx(1.0)


WALLED = [s for s, g in GRIDS.items() if not getattr(g, "periodic", False)]  # shear cell's


@pytest.mark.parametrize("scheme", WALLED)
def test_grid_interpolation_is_the_schemes_own(scheme):
    """FD: exact for linear functions (piecewise linear); Chebyshev: exact for polynomials
    of degree < n (the collocation polynomial)."""
    g = GRIDS[scheme](30.0, 17, "upwind")
    z = np.linspace(0, 30, 7)
    f = (lambda x: 2 - 0.1 * x) if scheme == "fd" else (lambda x: (x / 30) ** 9 - x / 30)
    vals = np.stack([f(g.z), 2 * f(g.z)])
    out = g.interpolate(vals, z)
    assert out.shape == (2, 7)
    assert np.allclose(out, np.stack([f(z), 2 * f(z)]), atol=1e-12)


@pytest.mark.parametrize("n", [3, 6, 41])
def test_shear_cell_walls_are_todays(n):
    """The named constructor (what ShearCellModel builds) and a model's walls give the
    unknowns of (3.9): every phi, u and w without their two wall nodes, in that order."""
    today = [*range(n), *range(n + 1, 2 * n - 1), *range(2 * n + 1, 3 * n - 1)]
    values = np.zeros((3, n))
    values[1, -1] = 0.7
    for w in (Walls.shear_cell(n, u_top=0.7), Walls.shear_cell(n, 0.0, 0.7)):
        assert w.unknown.tolist() == today
        assert np.array_equal(w.values, values)
        y = np.arange(len(today), dtype=float) + 1
        assert np.array_equal(w.full(y).reshape(-1)[today], y)
    m = ShearCellModel.from_case(small("continuum.nz=17"))
    assert m.walls.unknown.tolist() == [*range(17), *range(18, 33), *range(35, 50)]
    assert m.walls.values[1, -1] == m.u_top == 1.0


def test_walls_declared_per_field_and_wall_round_trip():
    """Another geometry: w fixed at the top only (u and phi free everywhere)."""
    n = 5
    w = Walls(n, dirichlet={("w", "top"): 0.25})
    assert w.unknown.tolist() == list(range(3 * n - 1))
    y = np.random.default_rng(1).random(3 * n - 1)
    full = w.full(y)
    assert full.shape == (3, n) and full[2, -1] == 0.25
    assert np.array_equal(full.reshape(-1)[:-1], y)
    assert np.array_equal(w.pack(full), y)
    assert np.array_equal(w.full(w.pack(full)), full)
    both = Walls(n, dirichlet={("phi", "bottom"): 0.6, ("u", "top"): 2.0})
    assert both.unknown.tolist() == [*range(1, n), *range(n, 2 * n - 1), *range(2 * n, 3 * n)]
    f = both.full(np.zeros(3 * n - 2))
    assert f[0, 0] == 0.6 and f[1, -1] == 2.0 and np.count_nonzero(f) == 2
    with pytest.raises(ValueError, match="'p', 'top'"):
        Walls(n, dirichlet={("p", "top"): 0.0})
    with pytest.raises(TypeError):
        Walls(n, u_top=1.0)                       # the shear cell is Walls.shear_cell


def test_periodic_interpolation_wraps():
    """The periodic grid: node values at the nodes, the mean of the last and the first
    node half a cell past the last (z = H - h/2), period H."""
    g = GRIDS["periodic"](30.0, 12)
    vals = np.random.default_rng(1).random((2, 12))
    out = g.interpolate(vals, np.array([0.0, g.z[5], 30.0 - g.h / 2, 30.0 + g.z[3]]))
    assert np.allclose(out[:, 0], vals[:, 0]) and np.allclose(out[:, 1], vals[:, 5])
    assert np.allclose(out[:, 2], 0.5 * (vals[:, -1] + vals[:, 0]))
    assert np.allclose(out[:, 3], vals[:, 3])


@pytest.mark.parametrize("scheme", WALLED)
def test_pack_unpack_round_trip(scheme):
    m = ShearCellModel.from_case(small(f"continuum.scheme={scheme}"))
    y = np.random.default_rng(0).random(m.size)
    assert np.array_equal(m.pack(*m.unpack(y)), y)
