"""The semi-discrete shear cell: dy/dt = f(y) and its exact Jacobian (method of lines).

Equations (3.13)-(3.15) / (5.3)-(5.6) written with the rheology's local flux functions
T = tau_xz(phi, u_z, w_z) and S = sigma_zz(phi, u_z, w_z) (:mod:`continuum.rheology`):

    phi_t = -(phi w)_z,    u_t = T_z/phi - w u_z,    w_t = S_z/phi - w w_z,

walls u(0) = 0, u(H) = 1, w(0) = w(H) = 0 (3.9) (:class:`continuum.grid.Walls`), phi
free. The grid (the interface of :mod:`continuum.grid`: ``FDGrid``, ``ChebyshevGrid``)
supplies the linear operators: A (nodes -> stress points, mean), G (gradient at stress
points), Div (stress points -> nodes), the phi flux and the nodal advection. The state is
``y = [phi (N), u (N-2 interior), w (N-2 interior)]``.

The Jacobian is assembled by the chain rule from those operators and the exact
(complex-step) derivatives of T and S, e.g. d(T_z/phi)/du = diag(1/phi) Div diag(dT/du_z) G,
by the grid's own assembler (``grid.jacobian_assembler``): FD from its 27 diagonals, CSC or
the node-major band for CVODE (:class:`continuum.grids.fd.FDJacobian`); Chebyshev dense
(:class:`continuum.grids.chebyshev.ChebyshevJacobian`). :meth:`jacobian_operators` is the generic
operator-algebra version both are tested against. The upwind choice is frozen at the
current state (the exact derivative away from w = 0).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from continuum import jit
from continuum.grid import Walls, grid_from_case
from continuum.rates import domain_margins, rhs_into
from continuum.rheology import Rheology, chi, rheology_from_case, stress_power


class ShearCellModel:
    """Right-hand side, Jacobian and diagnostics of one discretised case."""

    def __init__(self, grid, rheology: Rheology, u_top: float = 1.0):
        self.grid, self.rheo, self.u_top = grid, rheology, float(u_top)
        self.n = grid.n
        self.walls = Walls.shear_cell(grid.n, u_top=self.u_top)
        # indices of the unknowns in the full (phi, u, w) vector of length 3n
        self.unknown = self.walls.unknown
        self.size = self.unknown.size
        self._full = self.walls.full(np.zeros(self.size))   # (phi, u, w) on all nodes
        self._jac = grid.jacobian_assembler(self)
        self._rhs_into = jit.compiled(rhs_into, grid.params, rheology.params)
        self.domain_margins = jit.compiled(domain_margins, grid.params, rheology.params)
        if self._rhs_into is not rhs_into:        # compile (or load) now, not mid-run
            y = np.full(self.size, 0.5)
            y.flags.writeable = False
            jit.warm(self._rhs_into, y, self.unknown, self._full.copy(), grid.params,
                     rheology.params, np.empty(self.size))
            jit.warm(self.domain_margins, y, self.unknown[:1], 1.0, np.empty(2))
        self.band_order, self.bandwidth = self._jac.band_order, self._jac.bandwidth

    @classmethod
    def from_case(cls, case):
        return cls(grid_from_case(case), rheology_from_case(case))

    # -- state packing ----------------------------------------------------------------------
    def pack(self, phi, u, w):
        """The unknowns of the fields (phi, u, w) given on all nodes (the walls dropped)."""
        return self.walls.pack(np.stack((phi, u, w)))

    def unpack(self, y):
        """(phi, u, w) on all nodes, the walls set by (3.9)."""
        phi, u, w = self.walls.full(y, y.dtype)
        return phi, u, w

    def flux_state(self, y):
        """For the Jacobian: (phi, u, w) on the nodes, (phi, u_z, w_z) at the stress points,
        and the fluxes with their exact derivatives there, (T, S, dT, dS)."""
        phi, u, w = self.unpack(y)
        at = self.grid.at_stress_points(phi, u, w)
        return (phi, u, w), at, self.rheo.flux_derivatives(*at)

    def in_domain(self, y) -> bool:
        """The state is finite and 0 < phi < phi_c everywhere (else the run has blown up)."""
        phi = y[:self.n]
        return bool(np.all(np.isfinite(y)) and phi.min() > 0
                    and phi.max() < self.rheo.mat.phi_c)

    def mass_weights(self):
        """m over the unknowns (block order): mass (3.11) = m @ y; m^T J = 0 exactly."""
        m = np.zeros(self.size)
        m[:self.n] = self.grid.weights                 # phi: the first n unknowns
        return m

    def initial_state(self, field):
        z = self.grid.z
        return self.pack(field.phi(z), field.u(z), field.w(z))

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y, out=None, index=None):
        """dy/dt of (3.13)-(3.15) / (5.3)-(5.5) (:func:`rhs_into`, compiled when
        :mod:`continuum.jit` can, else in numpy).

        ``index`` places the entries of ``y`` (and of the result) in the flat
        (phi, u, w) x node array; default :attr:`unknown`, the block order of :meth:`pack`
        (the CVODE backend passes the node-major order)."""
        idx = self.unknown if index is None else index
        if out is None:
            out = np.empty(idx.size)
        if y.flags.writeable:            # one compiled signature: CVODE's y is read-only
            y = y.view()
            y.flags.writeable = False
        self._rhs_into(y, idx, self._full, self.grid.params, self.rheo.params, out)
        return out

    def rhs_kernel(self, index):
        """``(f, index, Y, g, r)``: ``f(y, index, Y, g, r, out)`` writes dy/dt at ``index``
        into ``out`` for a read-only ``y`` -- :meth:`rhs` without its per-call checks, for
        an integrator calling it thousands of times (the CVODE backend)."""
        return self._rhs_into, index, self._full, self.grid.params, self.rheo.params

    # -- Jacobian ---------------------------------------------------------------------------
    def jacobian_node_major(self, t, y, out):
        """Write the Jacobian, rows and columns in the node-major order ``band_order`` (a
        grid with a banded Jacobian), into the band of the dense array ``out``."""
        self._jac.node_major(y, out)

    def jacobian(self, t, y):
        """Exact Jacobian in the grid assembler's format (FD: CSC; Chebyshev: dense)."""
        return self._jac.jacobian(y)

    def jacobian_operators(self, t, y):
        """The Jacobian by operator algebra (sparse, any grid), returned in the format of
        :meth:`jacobian`: the reference the fast assemblers are tested against."""
        g = self.grid
        (phi, u, w), _, (T, S, dT, dS) = self.flux_state(y)
        csr = sp.csr_matrix

        def rows(v, M):
            return sp.diags(v) @ csr(M)

        A, G, Div = csr(g.A), csr(g.G), csr(g.Div)
        inv_phi = 1 / phi
        Fphi, Fw = map(csr, g.mass_flux_jac(phi, w))
        Jpp = -(Div @ Fphi)
        Jpw = -(Div @ Fw)
        Jpu = 0 * Jpp

        def momentum(dX, X):
            """d(X_z/phi) w.r.t. (phi, u, w) for X = T or S."""
            divX = g.div(X)
            jphi = rows(inv_phi, Div @ rows(dX[0], A)) - sp.diags(divX * inv_phi ** 2)
            ju = rows(inv_phi, Div @ rows(dX[1], G))
            jw = rows(inv_phi, Div @ rows(dX[2], G))
            return jphi, ju, jw

        Juphi, Juu, Juw = momentum(dT, T)
        Jwphi, Jwu, Jww = momentum(dS, S)
        adv_w_u, adv_f_u = map(csr, g.advect_jac(w, u))
        adv_w_w, adv_f_w = map(csr, g.advect_jac(w, w))
        Juu = Juu - adv_f_u
        Juw = Juw - adv_w_u
        Jww = Jww - adv_f_w - adv_w_w
        J = sp.bmat([[Jpp, Jpu, Jpw], [Juphi, Juu, Juw], [Jwphi, Jwu, Jww]], format="csr")
        k = self.unknown
        return self._jac.finish(J[k][:, k])

    def sparsity(self):
        """Structural non-zeros of the Jacobian (for a finite-difference Jacobian baseline);
        None when the grid's Jacobian is dense."""
        return self._jac.sparsity()

    # -- diagnostics ------------------------------------------------------------------------
    def stacked_fields(self, y):
        """(phi, u, w) on all nodes of the unknowns ``y`` (size,) or stacked (nt, size)."""
        Y = np.empty(np.shape(y)[:-1] + (3 * self.n,))
        Y[...] = self._full.reshape(-1)          # the wall values
        Y[..., self.unknown] = y
        return np.moveaxis(Y.reshape(Y.shape[:-1] + (3, self.n)), -2, 0)

    def diagnostics(self, y, stresses=None):
        """|w|max, mass (3.11), dissipation (B 3) integrated over z, max chi (A 18) of the
        state ``y``: floats, or arrays (nt,) for states stacked as ``y`` (nt, size).
        ``stresses(phis, u_z, w_z) -> (T, S)``: the stresses at the stress points (default
        the rheology's flux functions; a model with an extra field passes its own)."""
        return field_diagnostics(self.grid, self.rheo, *self.stacked_fields(y), stresses)


def field_diagnostics(g, rheo, phi, u, w, stresses=None):
    """|w|max, mass (3.11), dissipation (B 3) integrated over z, max chi (A 18) of the fields
    (phi, u, w) on the nodes of grid ``g`` (stacked along leading axes: arrays), the
    stresses ``stresses(phis, u_z, w_z)`` (default ``rheo``'s flux functions)."""
    phis, uz, wz = g.at_stress_points(phi, u, w)
    T, S = (stresses or rheo.stresses)(phis, uz, wz)
    out = {
        "w_max": np.max(np.abs(w), axis=-1),
        "mass": phi @ g.weights,
        "dissipation": stress_power(T, S, uz, wz) @ g.stress_weights,
        "chi_max": np.max(chi(rheo.mat, phis, uz, wz), axis=-1),
    }
    return {k: float(v) if np.ndim(v) == 0 else v for k, v in out.items()}
