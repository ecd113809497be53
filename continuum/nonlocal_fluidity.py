"""iCIDR with a non-local granular fluidity: ``continuum.rheology = "fluidity"`` (issue 20).

iCIDR's deviatoric stress (5.2), tau = M sqrt(p)/Psi grad u, is a fluidity law
tau = p grad u / g with the *local* fluidity g_loc = Psi sqrt(p)/M = |grad u|/mu_iCIDR
(Kamrin & Koval 2012's g = gamma_dot/mu; with (5.6) g_loc = 2 (R - w_z)/M^2, finite at
phi = phi_c). This model makes g a field with its own dynamics: the dynamic form of the
non-local granular fluidity model (Kamrin & Henann, Soft Matter 11, 179, 2015; the steady
model of Kamrin & Koval, PRL 108, 178301, 2012 and Henann & Kamrin, PNAS 110, 6730, 2013),

    t_g g_t = A^2 d^2 g_zz - (mu_s - mu) g - b sqrt(rho_* d^2/p) mu g^2,

with mu = |tau|/p = |grad u|/g the stress ratio the fluidity carries, so that mu g = |grad u|
and the last term is b I g = (mu_loc - mu_s) g for their linear local law mu_loc = mu_s + b I.
With iCIDR's local law in its place (mu_loc = |grad u|/g_loc):

    t_g g_t = A^2 d^2 g_zz + |grad u| - mu_loc g = A^2 d^2 g_zz - mu_loc (g - g_loc),
    t_g = T0 d sqrt(rho_*/p).

At fixed strain rate g relaxes to g_loc at the rate mu_loc/t_g over the length A d/sqrt(mu_loc);
at fixed stress ratio (the reading of Kamrin & Koval's steady model, mu given by the
momentum balance) the same equation linearises to the cooperativity length
xi = A d/sqrt(|mu - mu_s|), which diverges at the yield point as Bouzid et al. (2013)
measured. The equation is linear in g, so g stays positive (g_loc > 0, g_zz of a minimum
>= 0).

and the stresses tau_xz = p u_z/g, sigma_zz = -p + p w_z/g, with p iCIDR's (5.1, corrected
5.6): the compressibility (5.3)-(5.6) is iCIDR's unchanged, only the friction becomes
non-local. A = ``material.fluidity_A``, T0 = ``material.fluidity_T0``. At A = 0, g relaxes
to g_loc in t_g and the model is iCIDR as T0 -> 0; in a homogeneous steady state
g = g_loc and the model is iCIDR exactly. The walls of the shear cell are the symmetry
planes of the periodic Lees-Edwards cell (point reflection about z = 0 and H/2), where the
scalar g is even: g_z = 0 there.

Discretisation (FD only): g lives at the stress points (faces), where it is used, as a
cell-centred finite-volume field whose wall ghost values mirror the first face (g_z = 0);
phi, u, w as in :class:`continuum.model.ShearCellModel`, the conservation laws through the
same :func:`continuum.rates.transport_rates` (mass conserved to round-off). The Jacobian is
exact: complex-step derivatives of the right-hand side on groups of columns that share no
row (:meth:`FluidityModel.jacobian`, 20 complex evaluations whatever Nz). Runs on scipy's
BDF (no compiled kernel for CVODE: ``continuum.integrator = "cvode"`` falls back with a
notice).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg)

from continuum.fd import FDRecord
from continuum.grid import gradient, grid_from_case, to_stress_points
from continuum.model import ShearCellModel
from continuum.rates import transport_rates
from continuum.rheology import _icidr_sqrt_pressure, chi, rheology_from_case, stress_power
from icidr import forms

_CSTEP = 1e-30
_GROUP = 5         # columns 5 positions apart share no row (a column reaches +-1.5)
_REACH = 2.0


def local_state(phis, u_z, w_z, q):
    """iCIDR at the stress points: (p, g_loc) = (p of (5.6), Psi sqrt(p)/M), the latter as
    2 (R - w_z)/M^2 (the same, finite at Psi = 0)."""
    Psi = forms.psi_of(phis, q.phi)
    M = forms.mu_of(Psi, q.mu)
    s = _icidr_sqrt_pressure(M, Psi, u_z, w_z)
    R = np.sqrt(w_z * w_z + M * M * (u_z * u_z + w_z * w_z) / 4)
    return s * s, 2 * (R - w_z) / (M * M)


def face_laplacian(g, h):
    """g_zz at the faces, g_z = 0 at both walls (ghost faces mirror the first ones)."""
    out = np.empty_like(g)
    out[1:-1] = g[2:] - 2 * g[1:-1] + g[:-2]
    out[0] = g[1] - g[0]
    out[-1] = g[-2] - g[-1]
    return out / (h * h)


def fluidity_rates(Y, gf, grec, q, A, T0, mu_s):
    """(phi_t, u_t, w_t) at the nodes (3, N) and g_t at the faces (N - 1,) of the fields
    Y = (phi, u, w) and the face fluidity ``gf`` (module doc; ``mu_s`` is not used by the
    iCIDR-local form, it is the yield point of the xi reading)."""
    Z = gradient(Y[1:], grec)
    u_z, w_z = Z[0], Z[1]
    p, g_loc = local_state(to_stress_points(Y[0], grec), u_z, w_z, q)
    T = p * u_z / gf
    S = -p + p * w_z / gf
    R = transport_rates(Y, Z, T, S, grec)
    rate = np.sqrt(u_z * u_z + w_z * w_z)
    G = np.sqrt(p) / T0 * (A * A * face_laplacian(gf, grec.h) + rate - rate / g_loc * gf)
    return R, G


class FluidityModel:
    """The shear cell of :class:`continuum.model.ShearCellModel` with the fluidity g at the
    faces as an extra field: unknowns ``[phi, u, w (the base model's), g (N - 1)]``."""

    extra_fields = ("g",)
    integrators = ("scipy",)
    band_order = bandwidth = None

    def __init__(self, grid, rheology, u_top: float = 1.0):
        if not isinstance(grid.params, FDRecord):
            raise ValueError("continuum.rheology = 'fluidity' needs continuum.scheme = 'fd' "
                             f"(got a {type(grid).__name__})")
        self.base = ShearCellModel(grid, rheology, u_top)
        self.grid, self.rheo, self.n = grid, rheology, grid.n
        m = rheology.mat
        self.A, self.T0, self.mu_s = float(m.fluidity_A), float(m.fluidity_T0), float(m.mu_s)
        self.nb = self.base.size
        self.size = self.nb + grid.n - 1
        self.unknown = self.base.unknown
        self._groups, self._rows = self._colouring()

    @classmethod
    def from_case(cls, case):
        return cls(grid_from_case(case), rheology_from_case(case))

    # -- state ------------------------------------------------------------------------------
    def full(self, y, dtype=None):
        return self.base.walls.full(y[:self.nb], dtype), y[self.nb:]

    def unpack(self, y):
        phi, u, w = self.base.walls.full(y[:self.nb], y.dtype)
        return phi, u, w

    def extra(self, y) -> dict:
        """{"g": the fluidity at the faces (grid.stress_z)}."""
        return {"g": np.asarray(y[self.nb:]).copy()}

    def local_fluidity(self, phi, u, w):
        at = self.grid.at_stress_points(phi, u, w)
        return local_state(*at, self.rheo.params)

    def initial_state(self, field):
        z = self.grid.z
        phi, u, w = field.phi(z), field.u(z), field.w(z)
        _, g_loc = self.local_fluidity(phi, u, w)
        return np.concatenate((self.base.pack(phi, u, w), g_loc))

    def in_domain(self, y) -> bool:
        """The base model's domain and g > 0."""
        return bool(self.base.in_domain(y[:self.nb]) and np.all(y[self.nb:] > 0))

    def mass_weights(self):
        m = np.zeros(self.size)
        m[:self.nb] = self.base.mass_weights()
        return m

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y, out=None, index=None):
        Y, gf = self.full(y, np.result_type(y, float))
        R, G = fluidity_rates(Y, gf, self.grid.params, self.rheo.params, self.A, self.T0,
                              self.mu_s)
        res = np.concatenate((R.reshape(-1)[self.unknown], G))
        if out is not None:
            out[:] = res
            return out
        return res

    # -- Jacobian: complex step on groups of columns that share no row ---------------------
    def _positions(self):
        node = (self.unknown % self.n).astype(float)
        field = self.unknown // self.n
        faces = np.arange(self.n - 1) + 0.5
        return np.concatenate((node, faces)), np.concatenate((field, np.full(self.n - 1, 3)))

    def _colouring(self):
        pos, field = self._positions()
        key = field * _GROUP + np.floor(pos).astype(int) % _GROUP
        groups = [np.flatnonzero(key == k) for k in np.unique(key)]
        rows = []
        for cols in groups:     # for each row, the group's column within reach (or -1)
            d = np.abs(pos[:, None] - pos[cols][None, :])
            near = np.argmin(d, axis=1)
            ok = d[np.arange(len(pos)), near] <= _REACH
            rows.append(np.where(ok, cols[near], -1))
        return groups, rows

    def jacobian(self, t, y):
        """The exact Jacobian (CSC): derivatives by the complex step, one evaluation per
        group of columns 5 positions apart (module doc)."""
        y = np.asarray(y, float)
        R, C, V = [], [], []
        for cols, col_of_row in zip(self._groups, self._rows):
            yc = y.astype(complex)
            yc[cols] += 1j * _CSTEP
            d = self.rhs(0.0, yc).imag / _CSTEP
            r = np.flatnonzero((col_of_row >= 0) & (d != 0))
            R.append(r)
            C.append(col_of_row[r])
            V.append(d[r])
        return sp.csc_matrix((np.concatenate(V), (np.concatenate(R), np.concatenate(C))),
                             shape=(self.size, self.size))

    def sparsity(self):
        rows = np.concatenate([np.flatnonzero(c >= 0) for c in self._rows])
        cols = np.concatenate([c[c >= 0] for c in self._rows])
        return sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(self.size,) * 2)

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostics(self, y):
        """As :meth:`ShearCellModel.diagnostics` with this model's stresses, plus the
        smallest fluidity ``g_min``."""
        ys = np.atleast_2d(y)
        keys = ("w_max", "mass", "dissipation", "chi_max", "g_min")
        out = {k: [] for k in keys}
        g = self.grid
        for yy in ys:
            phi, u, w = self.unpack(yy)
            gf = yy[self.nb:]
            phis, uz, wz = g.at_stress_points(phi, u, w)
            p, _ = local_state(phis, uz, wz, self.rheo.params)
            T, S = p * uz / gf, -p + p * wz / gf
            out["w_max"].append(np.max(np.abs(w)))
            out["mass"].append(phi @ g.weights)
            out["dissipation"].append(stress_power(T, S, uz, wz) @ g.stress_weights)
            out["chi_max"].append(np.max(chi(self.rheo.mat, phis, uz, wz)))
            out["g_min"].append(gf.min())
        res = {k: np.array(v) for k, v in out.items()}
        if np.ndim(y) == 1:
            return {k: float(v[0]) for k, v in res.items()}
        return res


def steady_fluidity(tau, p, mat, A: float, h: float, *, tol: float = 1e-12,
                    max_iter: int = 200) -> np.ndarray:
    """The steady fluidity g(z) under given stresses, on a periodic grid of spacing ``h``:
    the steady form of the model's g equation with w = 0, where |grad u| = g |tau|/p,
    I = |grad u|/sqrt(p) and mu_loc = mu(I) (iCIDR's local law at w = 0, Psi(phi) = I):

        A^2 g_zz = g (mu(g |tau|/p^{3/2}) - |tau|/p),

    Kamrin & Koval's steady model with the steady fit's mu(I) ("stress given": tau(z) from
    the force balance, p from the cell). ``tau``, ``p``: arrays on the grid; ``mat`` a
    :class:`continuum.rheology.Material`. Below yield (|tau|/p < mu_s) the local solution is
    g = 0; A > 0 carries fluidity into it (creep). Newton's method from the local solution
    (plus a small positive floor, so it finds the flowing branch, not g = 0)."""
    m = np.abs(tau) / p
    if np.any(m >= mat.mu_d):
        raise ValueError(f"steady_fluidity: |tau|/p reaches {m.max():.4g} >= mu_d = "
                         f"{mat.mu_d:.4g}: no steady flow (mu(I) < mu_d for every I)")
    scale = np.abs(tau) / p ** 1.5                          # I = scale g
    I_loc = np.zeros_like(m)
    ok = (m > mat.mu_s) & (m < mat.mu_d)                    # invert mu(I) = m
    I_loc[ok] = _inverse_mu(mat, m[ok])
    g = np.maximum(I_loc / scale, 1e-6 * np.max(I_loc / scale))
    n = g.size
    D2 = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1],
                  shape=(n, n), format="lil")
    D2[0, -1] = D2[-1, 0] = 1.0
    D2 = (D2.tocsc() / (h * h)) * (A * A)
    for _ in range(max_iter):
        I = scale * g
        mu = mat.mu(I)
        dmu = np.imag(mat.mu(I + 1j * 1e-30 * np.maximum(I, 1e-300))) / (1e-30 * np.maximum(I, 1e-300))
        F = D2 @ g - g * (mu - m)
        J = D2 - sp.diags(mu - m + I * dmu)
        step = sp.linalg.spsolve(J.tocsc(), -F)
        new = g + step
        k = 1.0
        while np.any(new <= 0) and k > 1e-6:                 # damped: g stays positive
            k *= 0.5
            new = g + k * step
        if np.max(np.abs(new - g)) <= tol * np.max(np.abs(new)):
            return new
        g = new
    raise RuntimeError(f"steady_fluidity: no convergence in {max_iter} Newton steps (A = {A})")


def _inverse_mu(mat, m, lo=1e-12, hi=1e3):
    """I with mu(I) = m (mu increasing), by bisection on arrays (any mu form)."""
    a, b = np.full_like(m, lo), np.full_like(m, hi)
    for _ in range(200):
        c = np.sqrt(a * b)
        up = mat.mu(c) < m
        a, b = np.where(up, c, a), np.where(up, b, c)
    return np.sqrt(a * b)
