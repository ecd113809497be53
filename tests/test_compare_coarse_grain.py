"""Coarse-graining known answers: area split, lattice phi, linear u, (C 1) by hand, LE images."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from compare.cg.coarse_grain import bin_fields, fluidity, n_bins, shear_rate
from compare.cg.frames import Frame, stack
from compare.cg.kernel import kernel_fields


def frame(y, r, vx=None, vy=None, stress=None, lx=10.0, ly=10.0, bias="none", V0=1.0):
    y = np.asarray(y, float)
    r = np.broadcast_to(np.asarray(r, float), y.shape).copy()
    z = np.zeros_like(y)
    return Frame(y=y, vx=z if vx is None else np.asarray(vx, float),
                 vy=z if vy is None else np.asarray(vy, float), radius=r,
                 mass=np.pi * r * r, stress=stress, lx=lx, ly=ly, V0=V0,
                 stress_bias=bias)


def segment_area(r, depth):
    """Area of the part of a disk of radius r within ``depth`` of its edge (textbook formula)."""
    return r * r * math.acos((r - depth) / r) - (r - depth) * math.sqrt(2 * r * depth - depth ** 2)


def test_single_disk_straddling_two_bins_gives_exact_area_split():
    r, y = 0.5, 2.2  # bin edge at z = 2 cuts 0.3 off the bottom of the disk
    p = bin_fields(frame([y], r), bin_height=2.0)
    A = np.pi * r * r
    below = segment_area(r, r - (y - 2.0))
    # independent: integrate the chord length 2 sqrt(r^2 - s^2) below the edge
    below_quad = quad(lambda s: 2 * math.sqrt(r * r - s * s), -r, 2.0 - y)[0]
    assert below == pytest.approx(below_quad, rel=1e-9)
    area = p.phi[0] * 10.0 * 2.0
    np.testing.assert_allclose(area[[0, 1]], [below, A - below], rtol=1e-12)
    assert np.all(area[2:] == 0) and area.sum() == pytest.approx(A, rel=1e-14)
    c = bin_fields(frame([y], r), bin_height=2.0, method="centre")
    assert c.phi[0, 1] * 20.0 == pytest.approx(A) and c.phi[0, 0] == 0


@pytest.mark.parametrize("method", ["area", "centre"])
@pytest.mark.parametrize("offset", [0.0, 0.137, 0.5, 0.93])
def test_lattice_gives_exact_phi(method, offset):
    # triangular lattice, row spacing b = 1, spacing a along x; bins hold 2 whole periods,
    # rows at arbitrary offset (some straddle bin edges and the LE boundary)
    a, r, H, n_row = 2 / math.sqrt(3), 0.45, 10.0, 12
    ys, xs = [], []
    for k in range(10):
        for i in range(n_row):
            xs.append((i + 0.5 * (k % 2)) * a)
            ys.append((k + offset) % H)
    p = bin_fields(frame(ys, r, lx=n_row * a, ly=H), bin_height=2.0, method=method)
    np.testing.assert_allclose(p.phi[0], np.pi * r * r / a, rtol=1e-12)


def test_linear_velocity_gives_linear_u_through_lees_edwards_images():
    # rows at z = k (k = 0..9): the z = 0 row straddles the LE boundary, its lower halves
    # are images at the top with vx + V0; u = V0 z/H must come out exactly linear
    H, r, n_row, V0 = 10.0, 0.45, 8, 1.0
    y = np.repeat(np.arange(10.0), n_row)
    p = bin_fields(frame(y, r, vx=V0 * y / H, lx=8.0, ly=H, V0=V0), bin_height=2.0)
    np.testing.assert_allclose(p.u[0], V0 * p.z / H, atol=1e-14)
    assert shear_rate(p)[0] == pytest.approx(V0 / H, rel=1e-12)
    # with a shifted linear field u = c + g z and the matching jump V0 = g H
    g, c = 0.3, -0.7
    p = bin_fields(frame(y, r, vx=c + g * y, lx=8.0, ly=H, V0=g * H), bin_height=2.0)
    np.testing.assert_allclose(p.u[0], c + g * p.z, atol=1e-13)


def test_two_pressed_disks_give_C1_contact_stress_by_hand():
    # disks 1 and 2 (r = 0.5) with centres 0.9 apart along n = (cos a, sin a), Hooke
    # force F = kn * overlap; (C 1): sigma = -(1/A) r (x) f (Cauchy sign), shared 1/2 each
    kn, r = 1e4, 0.5
    ang = 0.1
    dist = 0.9
    rij = dist * np.array([math.cos(ang), math.sin(ang)])
    f = kn * (2 * r - dist) * rij / dist
    per_atom = -0.5 * np.array([rij[0] * f[0], rij[1] * f[1], rij[0] * f[1]])
    y = [0.95, 0.95 + rij[1]]
    s = np.array([per_atom, per_atom])
    fr = frame(y, r, vx=[0.3, 0.3], vy=[0.2, 0.2], stress=s, lx=10.0, ly=10.0,
               bias="contact")
    p = bin_fields(fr, bin_height=2.0)
    A = 10.0 * 2.0
    expect = -np.array([rij[0] * f[0], rij[1] * f[1], rij[0] * f[1]]) / A
    np.testing.assert_allclose(p.sigma_contact[0, 0], expect, rtol=1e-12)
    np.testing.assert_allclose(p.sigma_kinetic[0, 0], 0.0, atol=1e-12)  # no fluctuation
    assert p.p[0, 0] == pytest.approx(rij @ f / (2 * A), rel=1e-12)
    tau = math.hypot((expect[0] - expect[1]) / 2, expect[2])
    assert p.mu[0, 0] == pytest.approx(tau / p.p[0, 0], rel=1e-12)
    # the same per-atom stress with LAMMPS's biased kinetic part added gives the same
    # contact stress once compare removes it
    m = np.pi * r * r
    vxp = 0.3 - 1.0 * np.asarray(y) / 10.0
    s_lmp = s - m * np.stack([vxp ** 2, np.full(2, 0.04), vxp * 0.2], -1)
    p2 = bin_fields(frame(y, r, vx=[0.3, 0.3], vy=[0.2, 0.2], stress=s_lmp, bias="deform"))
    np.testing.assert_allclose(p2.sigma_contact[0, 0], expect, rtol=1e-10)


def test_kinetic_stress_is_about_the_bin_mean_flow():
    # two equal disks in one bin moving at u +- dv: kinetic stress -(2 m dv^2)/A in xx only
    r, dv, u = 0.3, 0.05, 0.4
    fr = frame([1.0, 1.0], r, vx=[u + dv, u - dv], vy=[0.1, 0.1], ly=10.0)
    p = bin_fields(fr, bin_height=2.0, method="centre")
    m = np.pi * r * r
    np.testing.assert_allclose(p.sigma_kinetic[0, 0], [-2 * m * dv * dv / 20.0, 0, 0],
                               atol=1e-15)
    assert p.u[0, 0] == pytest.approx(u) and p.w[0, 0] == pytest.approx(0.1)


def test_lees_edwards_images_counted_once():
    H, r = 10.0, 0.5
    # a disk straddling z = 0: part in the bottom bin, the rest in the top bin, once
    p = bin_fields(frame([0.2], r, vx=[0.05], ly=H), bin_height=2.0)
    area = p.phi[0] * 20.0
    assert area[0] > 0 and area[-1] > 0 and np.all(area[1:-1] == 0)
    assert area.sum() == pytest.approx(np.pi * r * r, rel=1e-14)
    assert p.u[0, 0] == pytest.approx(0.05) and p.u[0, -1] == pytest.approx(1.05)
    # the same particle not yet remapped by LAMMPS (z = H + 0.2, vx + V0) is the same
    q = bin_fields(frame([H + 0.2], r, vx=[1.05], ly=H), bin_height=2.0)
    np.testing.assert_allclose(q.phi, p.phi, rtol=1e-12)
    np.testing.assert_allclose(q.u[:, [0, -1]], p.u[:, [0, -1]], rtol=1e-12)
    # mass is conserved for a random configuration with many straddlers
    rng = np.random.default_rng(1)
    y = rng.uniform(-0.5, H + 0.5, 500)
    rr = rng.choice([0.4, 0.5, 0.6], 500)
    p = bin_fields(frame(y, rr, ly=H), bin_height=2.0)
    assert (p.phi[0] * 20.0).sum() == pytest.approx(np.pi * np.sum(rr ** 2), rel=1e-12)


def test_stack_of_frames_equals_frames_one_by_one():
    rng = np.random.default_rng(2)
    frames = [frame(rng.uniform(0, 10, 50), 0.5, vx=rng.normal(size=50),
                    vy=rng.normal(size=50), stress=rng.normal(size=(50, 3))) for _ in range(4)]
    s = bin_fields(stack(frames))
    for i, f in enumerate(frames):
        one = bin_fields(f)
        for name in ("phi", "u", "w", "sigma"):
            np.testing.assert_allclose(getattr(s, name)[i], getattr(one, name)[0], rtol=1e-12)


def test_indexing_a_stack_gives_its_frames():
    rng = np.random.default_rng(3)
    frames = [frame(rng.uniform(0, 10, 20), 0.5, vx=rng.normal(size=20),
                    stress=rng.normal(size=(20, 3)), lx=10.0 + i) for i in range(3)]
    s = stack(frames)
    for i, f in enumerate(frames):
        for name in ("y", "vx", "vy", "radius", "mass", "stress"):
            np.testing.assert_array_equal(getattr(s[i], name), getattr(f, name))
        assert s[i].lx == f.lx and s[i].n_frames == 1
    assert s[1:].n_frames == 2 and np.array_equal(s[1:].lx, [11.0, 12.0])


def test_wrap_applies_the_lees_edwards_shift():
    from compare.cg.coarse_grain import _wrap

    y, vx = _wrap(frame([31.0, -1.0, 5.0], 0.5, vx=[1.5, -0.5, 0.2], ly=30.0).stacked())
    np.testing.assert_allclose(y, [[1.0, 29.0, 5.0]])
    np.testing.assert_allclose(vx, [[0.5, 0.5, 0.2]])


def test_bins_tile_the_cell():
    assert n_bins(30.0, 2.0) == 15 and n_bins(31.0, 2.0) == 16 and n_bins(1.0, 2.0) == 1
    p = bin_fields(frame([1.0], 0.4, ly=31.0), bin_height=2.0)
    assert p.bin_height == pytest.approx(31.0 / 16) and p.z[-1] == pytest.approx(31 - 31 / 32)


def smooth_configuration(n=40000, H=12.0, seed=3):
    """Point-like disks with density 1 + 0.5 sin(2 pi z/H) and smooth velocities + noise."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(0, H, 4 * n)
    keep = rng.uniform(0, 1.5, y.size) < 1 + 0.5 * np.sin(2 * np.pi * y / H)
    y = y[keep][:n]
    vx = y / H + 0.1 * np.sin(2 * np.pi * y / H) + 0.01 * rng.normal(size=y.size)
    vz = 0.05 * np.cos(2 * np.pi * y / H) + 0.01 * rng.normal(size=y.size)
    return frame(y, 0.01, vx=vx, vy=vz, lx=100.0, ly=H)


@pytest.mark.parametrize("kernel, widths", [("gaussian", [0.8, 0.4, 0.2, 0.1]),
                                            ("lucy", [2.4, 1.2, 0.6, 0.3])])
def test_kernel_fields_tend_to_bin_fields_as_the_kernel_narrows(kernel, widths):
    fr = smooth_configuration()
    bins = bin_fields(fr, bin_height=2.0, method="centre")
    sub = 80  # kernel points per bin, averaged over the bin
    errs = []
    for w in widths:
        k = kernel_fields(fr, n_points=6 * sub, width=w, kernel=kernel)
        err = 0.0
        for name in ("phi", "u", "w"):
            kb = getattr(k, name)[0].reshape(6, sub).mean(axis=1) if name == "phi" else \
                (getattr(k, name)[0] * k.rho[0]).reshape(6, sub).mean(1) / \
                k.rho[0].reshape(6, sub).mean(1)
            scale = np.abs(getattr(bins, name)[0]).max()
            err = max(err, np.abs(kb - getattr(bins, name)[0]).max() / scale)
        errs.append(err)
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.1 * errs[0] and errs[-1] < 5e-3, errs


@pytest.mark.parametrize("kernel, width", [("gaussian", 0.7), ("lucy", 1.5)])
def test_kernel_conserves_mass_and_uses_lees_edwards_images(kernel, width):
    H, n = 10.0, 200
    fr = frame([0.3, 5.0], 0.5, vx=[0.03, 0.5], ly=H, lx=4.0)
    k = kernel_fields(fr, n_points=n, width=width, kernel=kernel)
    dz = H / n
    assert (k.phi[0] * dz * 4.0).sum() == pytest.approx(2 * np.pi * 0.25, rel=1e-9)
    # near the top, only the image of the bottom disk contributes: vx + V0
    top = k.z > H - 0.2
    assert np.all(k.rho[0, top] > 0)
    np.testing.assert_allclose(k.u[0, top], 1.03, rtol=1e-12)


def _sheared_maxwellian(rng, nf, n, H, lx, kT, radii, V0=1.0):
    """Disks at random heights (centres in [0, H)), u = V0 y/H, and independent Gaussian
    fluctuations of variance kT/m per component (equipartition)."""
    y = rng.uniform(0.0, H, (nf, n))
    r = rng.choice(radii, (nf, n))
    m = np.pi * r * r
    s = np.sqrt(kT / m)
    vx = V0 * y / H + s * rng.normal(size=(nf, n))
    vy = s * rng.normal(size=(nf, n))
    return Frame(y=y, vx=vx, vy=vy, radius=r, mass=m, lx=np.full(nf, lx), ly=np.full(nf, H),
                 time=np.arange(nf, dtype=float), V0=V0, stress_bias="none")


@pytest.mark.parametrize("method,radii", [("centre", (0.4, 0.5, 0.6)), ("area", (0.5,))])
def test_uniform_shear_plus_maxwellian_gives_its_temperature(method, radii):
    # ~60 disks a bin: the fitted mean field (a, b of vx; w) takes 2 + 1 of the 2n degrees
    # of freedom, 2.5 % of Tg; the test resolves it (SE of the mean ~0.4 %)
    rng = np.random.default_rng(11)
    kT, H, nf, n = 2e-3, 20.0, 120, 600
    fr = _sheared_maxwellian(rng, nf, n, H, 10.0, kT, radii)
    p = bin_fields(fr, bin_height=2.0, method=method)
    if method == "centre":  # expected kT n/sum m in each bin
        j = np.floor(fr.y / p.bin_height).astype(int)
        n_b = np.stack([np.bincount(jj, minlength=10) for jj in j])
        m_b = np.stack([np.bincount(jj, mm, minlength=10) for jj, mm in zip(j, fr.mass)])
        expect = kT * n_b / m_b
    else:  # equal masses: kT/m
        expect = kT / (np.pi * 0.25)
    ratio = (p.Tg / expect).ravel()
    se = ratio.std(ddof=1) / np.sqrt(ratio.size)
    assert abs(ratio.mean() - 1) < 3 * se, (ratio.mean(), se)
    assert se < 0.006  # precise enough that the dof correction (0.025) matters:
    naive = ratio * (1 - 1.5 / 60)  # without it the mean would be 0.975
    assert abs(naive.mean() - 1) > 3 * se


@pytest.mark.parametrize("method", ["centre", "area"])
def test_pure_shear_inside_the_bins_is_no_temperature(method):
    rng = np.random.default_rng(5)
    H = 12.0
    y = rng.uniform(-0.3, H + 0.3, (3, 400))  # some not yet remapped: LE images
    r = rng.choice([0.4, 0.5, 0.6], (3, 400))
    vx = 0.3 + y / H  # u = const + V0 y/H, also through the images
    fr = Frame(y=y, vx=vx, vy=np.full_like(y, 0.02), radius=r, mass=np.pi * r * r,
               lx=np.full(3, 8.0), ly=np.full(3, H), time=np.arange(3.0), V0=1.0,
               stress_bias="none")
    p = bin_fields(fr, bin_height=2.0, method=method)
    assert np.all(np.isfinite(p.Tg))
    np.testing.assert_allclose(p.Tg, 0.0, atol=1e-12)
    # while the kinetic stress about the bin mean does count the within-bin shear
    assert np.all(p.sigma_kinetic[..., 0] < 0)


def test_fluidity_of_a_linear_profile_with_a_known_stress_ratio():
    # disks at the bin centres: u = y/H exactly (no within-bin spread, no kinetic stress),
    # contact stress sxx = syy = -p0, sxz = tau0 per unit area: mu = tau0/p0,
    # gamma_dot = 1/H in every bin (also across the Lees–Edwards boundary), g = p0/(tau0 H)
    H, lx, h = 10.0, 4.0, 2.0
    zc = (np.arange(5) + 0.5) * h
    y = np.repeat(zc, 4)
    r = np.full(y.shape, 0.3)
    p0, tau0 = 2.0, 0.7
    a = lx * h / 4  # each disk carries a quarter of its bin's area
    st = np.tile([-p0 * a, -p0 * a, tau0 * a], (y.size, 1))
    fr = Frame(y=y, vx=y / H, vy=np.zeros_like(y), radius=r, mass=np.pi * r * r, lx=lx,
               ly=H, stress=st, stress_bias="contact")
    p = bin_fields(fr, bin_height=h, method="centre")
    np.testing.assert_allclose(p.mu, tau0 / p0, rtol=1e-12)
    np.testing.assert_allclose(np.hypot(p.u_z, p.w_z), 1 / H, rtol=1e-12)
    g = fluidity(p.u_z, p.w_z, p.normal_difference, p.shear_stress, p.p)
    np.testing.assert_allclose(g, p0 / (tau0 * H), rtol=1e-12)
    # w_z counts in the rate: w = 0.01 sin(2 pi z/H) adds its centred difference
    k = 2 * np.pi / H
    fr2 = Frame(y=y, vx=y / H, vy=0.01 * np.sin(k * y), radius=r, mass=np.pi * r * r,
                lx=lx, ly=H, stress=st, stress_bias="contact")
    q = bin_fields(fr2, bin_height=h, method="centre")
    wz = 0.01 * np.sin(k * h) / h * np.cos(k * zc)  # centred difference of the sine, exact
    np.testing.assert_allclose(q.w_z[0], wz, atol=1e-14)
    g = fluidity(q.u_z, q.w_z, q.normal_difference, q.shear_stress, q.p)
    np.testing.assert_allclose(g[0], np.hypot(1 / H, wz) * p0 / tau0, rtol=1e-10)
    # a normal-stress difference counts in ||tau||: sxx - szz = 2 n0 gives mu = hypot(n0, tau0)/p0
    n0 = 0.3
    st2 = st.copy()
    st2[:, 0] -= n0 * a
    st2[:, 1] += n0 * a
    f3 = Frame(y=y, vx=y / H, vy=np.zeros_like(y), radius=r, mass=np.pi * r * r, lx=lx,
               ly=H, stress=st2, stress_bias="contact")
    q3 = bin_fields(f3, bin_height=h, method="centre")
    g3 = fluidity(q3.u_z, q3.w_z, q3.normal_difference, q3.shear_stress, q3.p)
    np.testing.assert_allclose(g3, p0 / (np.hypot(-n0, tau0) * H), rtol=1e-12)
