"""The semi-discrete shear cell: dy/dt = f(y) and its exact Jacobian (method of lines).

Equations (3.13)-(3.15) / (5.3)-(5.6) written with the rheology's local flux functions
T = tau_xz(phi, u_z, w_z) and S = sigma_zz(phi, u_z, w_z) (:mod:`continuum.rheology`):

    phi_t = -(phi w)_z,    u_t = T_z/phi - w u_z,    w_t = S_z/phi - w w_z,

walls u(0) = 0, u(H) = 1, w(0) = w(H) = 0 (3.9), phi free. The grid (``FDGrid`` or
``ChebyshevGrid``) supplies the linear operators: A (nodes -> stress points, mean), G
(gradient at stress points), Div (stress points -> nodes), the phi flux and the nodal
advection. The state is ``y = [phi (N), u (N-2 interior), w (N-2 interior)]``.

The Jacobian is assembled by the chain rule from those operators and the exact
(complex-step) derivatives of T and S, e.g. d(T_z/phi)/du = diag(1/phi) Div diag(dT/du_z) G.
FD: every equation at node i depends on nodes i-1, i, i+1 only, so J is 27 diagonals,
scattered into a fixed CSC pattern (:meth:`jacobian`) or into the band of a dense array in
the node-major order (:meth:`jacobian_node_major`, half-bandwidth 5, for CVODE's band LU).
Chebyshev: dense and exact
(column scalings of D and one matrix product). :meth:`jacobian_operators` is the generic
operator-algebra version both are tested against. The upwind choice is frozen at the
current state (the exact derivative away from w = 0).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from continuum.chebyshev import ChebyshevGrid
from continuum.fd import FDGrid
from continuum.rheology import Rheology, chi, rheology_from_case, stress_power

GRIDS = {"fd": FDGrid, "chebyshev": ChebyshevGrid}


def grid_from_case(case):
    c = case.continuum
    return GRIDS[c.scheme](case.cell.H, c.nz, c.transport)


class ShearCellModel:
    """Right-hand side, Jacobian and diagnostics of one discretised case."""

    def __init__(self, grid, rheology: Rheology, u_top: float = 1.0):
        self.grid, self.rheo, self.u_top = grid, rheology, float(u_top)
        n = grid.n
        self.n = n
        self.size = 3 * n - 4
        # indices of the unknowns in the full (phi, u, w) vector of length 3n
        self.unknown = np.concatenate([np.arange(n), n + np.arange(1, n - 1),
                                       2 * n + np.arange(1, n - 1)])
        self._full = np.zeros((3, n))                    # (phi, u, w) on all nodes; walls (3.9)
        self._full[1, -1] = self.u_top
        if not grid.dense:
            self._build_fd_pattern()

    @classmethod
    def from_case(cls, case):
        return cls(grid_from_case(case), rheology_from_case(case))

    # -- state packing ----------------------------------------------------------------------
    def pack(self, phi, u, w):
        return np.concatenate([phi, u[1:-1], w[1:-1]])

    def unpack(self, y):
        """(phi, u, w) on all nodes, the walls set by (3.9)."""
        n = self.n
        phi = y[:n]
        u = np.empty(n, dtype=y.dtype)
        w = np.zeros(n, dtype=y.dtype)
        u[0], u[-1] = 0.0, self.u_top
        u[1:-1] = y[n:2 * n - 2]
        w[1:-1] = y[2 * n - 2:]
        return phi, u, w

    def in_domain(self, y) -> bool:
        """The state is finite and 0 < phi < phi_c everywhere (else the run has blown up)."""
        phi = y[:self.n]
        return bool(np.all(np.isfinite(y)) and phi.min() > 0
                    and phi.max() < self.rheo.mat.phi_c)

    def initial_state(self, field):
        z = self.grid.z
        return self.pack(field.phi(z), field.u(z), field.w(z))

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y, out=None, index=None):
        """dy/dt of (3.13)-(3.15) / (5.3)-(5.5).

        ``index`` places the entries of ``y`` (and of the result) in the flat
        (phi, u, w) x node array; default :attr:`unknown`, the block order of :meth:`pack`
        (the CVODE backend passes the node-major order). All fields are processed
        stacked, so a call costs a few dozen array operations whatever the grid."""
        idx = self.unknown if index is None else index
        Y = self._full
        Y.reshape(-1)[idx] = y
        return np.take(self._rates(Y).reshape(-1), idx, out=out)

    def _rates(self, Y):
        """(phi_t, u_t, w_t) at all nodes from the full fields Y = (phi, u, w) (3, N)."""
        g = self.grid
        phi, w = Y[0], Y[2]
        Z = g.gradient(Y[1:])                                   # (u_z, w_z) at stress points
        F = np.empty((3, Z.shape[1]))
        F[0] = g.mass_flux(phi, w)
        F[1], F[2] = self.rheo.stresses(g.to_stress_points(phi), Z[0], Z[1])
        R = g.div(F)                                            # (F_z, T_z, S_z) at nodes
        R[0] *= -1.0
        R[1:] /= phi
        R[1:] -= w * g.nodal_from_gradient(w, Z)                # advection w u_z, w w_z
        return R

    # -- Jacobian ---------------------------------------------------------------------------
    def _build_fd_pattern(self):
        """Fixed CSC structure of the FD Jacobian: equation e at node i depends on variable
        v at nodes i-1, i, i+1 (27 diagonals), restricted to the unknowns."""
        n = self.n
        reduced = np.full(3 * n, -1)
        reduced[self.unknown] = np.arange(self.size)
        e, v, o, i = np.meshgrid(np.arange(3), np.arange(3), np.arange(3), np.arange(n),
                                 indexing="ij")
        j = i + o - 1
        ok = (j >= 0) & (j < n)
        r = np.where(ok, reduced[e * n + i], -1)
        c = np.where(ok, reduced[v * n + np.clip(j, 0, n - 1)], -1)
        keep = (r >= 0) & (c >= 0)
        src = np.ravel_multi_index(tuple(x[keep] for x in (e, v, o, i)), (3, 3, 3, n))
        rows, cols = r[keep], c[keep]
        order = sp.csc_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)),
                              shape=(self.size, self.size))
        self._csc_src = src[order.data.astype(int) - 1]
        self._csc_indices, self._csc_indptr = order.indices.copy(), order.indptr.copy()
        # node-major order of the unknowns: the Jacobian is banded in it (for banded LU)
        node = np.concatenate([np.arange(n), np.arange(1, n - 1), np.arange(1, n - 1)])
        var = np.repeat([0, 1, 2], [n, n - 2, n - 2])
        self.band_order = np.lexsort((var, node))
        pos = np.empty(self.size, dtype=int)
        pos[self.band_order] = np.arange(self.size)
        self.bandwidth = int(np.max(np.abs(pos[rows] - pos[cols])))
        self._band_src = src
        self._node_major_rc = pos[rows], pos[cols]       # entries of the node-major matrix

    def _fd_diagonals(self, y):
        """The 27 diagonals Jd[equation, variable, offset + 1, row node] of the FD Jacobian
        in full (phi, u, w) coordinates, from the face-flux derivatives (chain rule)."""
        g = self.grid
        n = self.n
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S, dT, dS = self.rheo.flux_derivatives(phis, uz, wz)
        Jd = np.zeros((3, 3, 3, n))
        h = g.h
        (pL, pR), (wL, wR) = g.mass_flux_face_derivatives(phi, w)
        Jd[0, 0] = -np.array(g.face_jacobian_to_nodes(pL, pR))
        Jd[0, 2] = -np.array(g.face_jacobian_to_nodes(wL, wR))
        inv_phi = 1 / phi
        for eq, X, dX in ((1, T, dT), (2, S, dS)):
            Jd[eq, 0] = g.face_jacobian_to_nodes(dX[0] / 2, dX[0] / 2)
            Jd[eq, 1] = g.face_jacobian_to_nodes(-dX[1] / h, dX[1] / h)
            Jd[eq, 2] = g.face_jacobian_to_nodes(-dX[2] / h, dX[2] / h)
            Jd[eq] *= inv_phi
            Jd[eq, 0, 1] -= g.div(X) * inv_phi ** 2
        Gn = np.array(g.node_gradient(w))                  # (3, n) lower, main, upper
        Jd[1, 1] -= w * Gn
        Jd[2, 2] -= w * Gn
        u_z, w_z = g.nodal_gradient(w, u, w)
        Jd[1, 2, 1] -= u_z                                   # d(w u_z)/dw = u_z
        Jd[2, 2, 1] -= w_z
        return Jd

    def jacobian_node_major(self, t, y, out):
        """Write the FD Jacobian, rows and columns in the node-major order ``band_order``,
        into the band of the dense array ``out`` (entries outside the pattern untouched)."""
        out[self._node_major_rc] = self._fd_diagonals(y).ravel()[self._band_src]

    def jacobian(self, t, y):
        """Exact Jacobian: CSC (FD, assembled from its 27 diagonals) or dense (Chebyshev)."""
        if self.grid.dense:
            return self._jacobian_dense(y)
        data = self._fd_diagonals(y).ravel()[self._csc_src]
        return sp.csc_matrix((data, self._csc_indices, self._csc_indptr),
                             shape=(self.size, self.size))

    def _jacobian_dense(self, y):
        """Collocation Jacobian (A = I, G = Div = D): column scalings and one matrix product."""
        g = self.grid
        n = self.n
        D = g.D
        phi, u, w = self.unpack(y)
        _, uz, wz = g.at_stress_points(phi, u, w)
        T, S, dT, dS = self.rheo.flux_derivatives(phi, uz, wz)
        inv_phi = 1 / phi
        inner = slice(1, n - 1)
        Di = D[:, inner]
        J = np.empty((self.size, self.size))
        p_, u_, w_ = slice(0, n), slice(n, 2 * n - 2), slice(2 * n - 2, 3 * n - 4)
        J[p_, p_] = -D * w                                  # -D diag(w)
        J[p_, u_] = 0.0
        J[p_, w_] = -Di * phi[inner]                        # -D diag(phi), interior columns
        prod = D[inner] @ np.hstack([dT[1][:, None] * Di, dT[2][:, None] * Di,
                                     dS[1][:, None] * Di, dS[2][:, None] * Di])
        m = n - 2
        r = inv_phi[inner, None]
        Dw = w[inner, None] * Di[inner]                     # w D on interior rows/columns
        for a, (X, dX) in enumerate(((T, dT), (S, dS))):
            rows_ = u_ if a == 0 else w_
            J[rows_, p_] = r * (D[inner] * dX[0])
            J[rows_, u_] = r * prod[:, (2 * a) * m:(2 * a + 1) * m]
            J[rows_, w_] = r * prod[:, (2 * a + 1) * m:(2 * a + 2) * m]
            divX = g.div(X)[inner]
            J[rows_.start + np.arange(m), 1 + np.arange(m)] -= divX * inv_phi[inner] ** 2
        J[u_, u_] -= Dw
        J[w_, w_] -= Dw
        uz_n, wz_n = D @ u, D @ w
        J[u_.start + np.arange(m), w_.start + np.arange(m)] -= uz_n[inner]
        J[w_.start + np.arange(m), w_.start + np.arange(m)] -= wz_n[inner]
        return J

    def jacobian_operators(self, t, y):
        """The Jacobian by operator algebra (dense for Chebyshev; sparse reference for FD)."""
        g = self.grid
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S, dT, dS = self.rheo.flux_derivatives(phis, uz, wz)
        dense = g.dense
        if dense:
            def rows(v, M):
                return v[:, None] * M

            def diag(v):
                return np.diag(v)
        else:
            def rows(v, M):
                return sp.diags(v) @ M

            def diag(v):
                return sp.diags(v)
        A, G, Div = g.A, g.G, g.Div
        inv_phi = 1 / phi
        Fphi, Fw = g.mass_flux_jac(phi, w)
        Jpp = -(Div @ Fphi)
        Jpw = -(Div @ Fw)
        Jpu = 0 * Jpp

        def momentum(dX, X):
            """d(X_z/phi) w.r.t. (phi, u, w) for X = T or S."""
            divX = g.div(X)
            jphi = rows(inv_phi, Div @ rows(dX[0], A)) - diag(divX * inv_phi ** 2)
            ju = rows(inv_phi, Div @ rows(dX[1], G))
            jw = rows(inv_phi, Div @ rows(dX[2], G))
            return jphi, ju, jw

        Juphi, Juu, Juw = momentum(dT, T)
        Jwphi, Jwu, Jww = momentum(dS, S)
        adv_w_u, adv_f_u = g.advect_jac(w, u)
        adv_w_w, adv_f_w = g.advect_jac(w, w)
        Juu = Juu - adv_f_u
        Juw = Juw - adv_w_u
        Jww = Jww - adv_f_w - adv_w_w
        blocks = [[Jpp, Jpu, Jpw], [Juphi, Juu, Juw], [Jwphi, Jwu, Jww]]
        k = self.unknown
        if dense:
            n = self.n
            sl = (slice(0, n), slice(1, n - 1), slice(1, n - 1))   # unknowns of phi, u, w
            off = np.cumsum([0, n, n - 2])
            J = np.empty((self.size, self.size))
            for a in range(3):
                for b in range(3):
                    J[off[a]:off[a] + (n if a == 0 else n - 2),
                      off[b]:off[b] + (n if b == 0 else n - 2)] = blocks[a][b][sl[a], sl[b]]
            return J
        J = sp.bmat(blocks, format="csr")
        return J[k][:, k].tocsc()

    def sparsity(self):
        """Structural non-zeros of the Jacobian (for a finite-difference Jacobian baseline)."""
        n = self.n
        if self.grid.dense:
            return None
        band = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n))
        return sp.bmat([[band] * 3] * 3, format="csr")[self.unknown][:, self.unknown]

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostics(self, y):
        """|w|max, mass (3.11), dissipation (B 3) integrated over z, max chi (A 18)."""
        g = self.grid
        phi, u, w = self.unpack(y)
        phis, uz, wz = g.at_stress_points(phi, u, w)
        T, S = self.rheo.stresses(phis, uz, wz)
        return {
            "w_max": float(np.max(np.abs(w))),
            "mass": float(g.weights @ phi),
            "dissipation": float(g.stress_weights @ stress_power(T, S, uz, wz)),
            "chi_max": float(np.max(chi(self.rheo.mat, phis, uz, wz))),
        }
