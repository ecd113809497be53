"""Finite differences on a uniform grid in conservative flux form (the paper's FD scheme).

Nodes z_i = i h, i = 0..N-1, h = H/(N-1), both walls included; faces at z_{i+1/2}.

* Stresses are evaluated at faces from ``phi_f = (phi_i + phi_{i+1})/2`` and the one-sided
  gradients ``(u_{i+1} - u_i)/h``, ``(w_{i+1} - w_i)/h``; the momentum equations take the
  difference of face stresses, ``(T_{i+1/2} - T_{i-1/2})/h``.
* **phi transport**: phi carries no boundary condition. Each node owns a control volume
  (width h, h/2 at the walls); (3.1) is integrated over it in the conservative form
  ``phi_t + (phi w)_z = 0`` with face fluxes ``F_{i+1/2} = phi* w_f``,
  ``w_f = (w_i + w_{i+1})/2`` and ``phi*`` the upwind value (``transport = 'upwind'``, first
  order, the paper's "first-order differences") or the face mean (``'centred'``, second
  order). The wall fluxes vanish because w = 0 there, so the trapezoid mass
  ``sum V_i phi_i`` is conserved to round-off and the wall nodes evolve by the one-sided
  half-cell balance ``phi_t = -2 F_{1/2}/h`` (no inflow condition is needed or imposed).
* The advective terms ``w u_z``, ``w w_z`` of (3.2)-(3.3) at nodes use the upwind
  one-sided difference (``'upwind'``) or the centred difference (``'centred'``).

The operators are applied by slicing (right-hand side); their derivatives are given as
tridiagonal diagonals (the fast Jacobian of :class:`continuum.model.ShearCellModel`) and as
``scipy.sparse`` matrices (the reference Jacobian). The upwind side is frozen at the
current state, which is the exact derivative away from w = 0.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class FDGrid:
    dense = False

    def __init__(self, H: float, nz: int, transport: str = "upwind"):
        if transport not in ("upwind", "centred"):
            raise ValueError(f"transport = {transport!r}: allowed 'upwind', 'centred'")
        self.H, self.n, self.transport = float(H), int(nz), transport
        self.z = np.linspace(0.0, self.H, self.n)
        self.h = self.H / (self.n - 1)
        V = np.full(self.n, self.h)
        V[0] = V[-1] = self.h / 2
        self.weights = V                                  # trapezoid rule: mass = weights @ phi
        self.stress_z = 0.5 * (self.z[1:] + self.z[:-1])  # faces
        self.stress_weights = np.full(self.n - 1, self.h)  # midpoint rule on faces
        n, h = self.n, self.h
        self.A = sp.diags([0.5, 0.5], [0, 1], shape=(n - 1, n), format="csr")
        self.G = sp.diags([-1 / h, 1 / h], [0, 1], shape=(n - 1, n), format="csr")
        # div: faces -> nodes, F_{-1/2} = F_{N-1/2} = 0
        self.Div = (sp.diags(1 / V) @ sp.diags([1.0, -1.0], [0, -1], shape=(n, n - 1))).tocsr()

    # -- operators applied to arrays (right-hand side) --------------------------------------
    def at_stress_points(self, phi, u, w):
        """(phi, u_z, w_z) at the faces."""
        u_z, w_z = self.gradient(np.stack((u, w)))
        return self.to_stress_points(phi), u_z, w_z

    def to_stress_points(self, phi):
        """phi at the faces, (phi_i + phi_{i+1})/2."""
        return 0.5 * (phi[1:] + phi[:-1])

    def gradient(self, f):
        """Face gradients (f_{i+1} - f_i)/h along the last axis (fields stacked in front)."""
        return (f[..., 1:] - f[..., :-1]) * (1 / self.h)

    def div(self, F):
        """Face fluxes -> node rates over the control volumes (last axis), F = 0 outside."""
        out = np.empty(F.shape[:-1] + (self.n,), dtype=F.dtype)
        out[..., 1:-1] = (F[..., 1:] - F[..., :-1]) * (1 / self.h)
        out[..., 0] = F[..., 0] * (2 / self.h)
        out[..., -1] = F[..., -1] * (-2 / self.h)
        return out

    def mass_flux(self, phi, w):
        """Face fluxes F_{i+1/2} = phi* w_f of (3.1) in conservative form."""
        wf = 0.5 * (w[1:] + w[:-1])
        if self.transport == "upwind":
            phis = np.where(wf >= 0, phi[:-1], phi[1:])
        else:
            phis = 0.5 * (phi[1:] + phi[:-1])
        return phis * wf

    def node_gradient(self, w):
        """Diagonals (lower, main, upper), indexed by row, of the nodal f_z used in w f_z:
        backward difference where w > 0, forward otherwise ('upwind'), or centred;
        one-sided at the walls (where w = 0 and the rows are unused by u and w)."""
        n, h = self.n, self.h
        lower, main, upper = np.zeros(n), np.zeros(n), np.zeros(n)
        if self.transport == "upwind":
            pos = (np.real(w) > 0).astype(float)
            main[:] = (2 * pos - 1) / h
            lower[1:] = -pos[1:] / h
            upper[:-1] = (1 - pos[:-1]) / h
        else:
            lower[1:] = -1 / (2 * h)
            upper[:-1] = 1 / (2 * h)
        main[0], upper[0] = -1 / h, 1 / h
        main[-1], lower[-1] = 1 / h, -1 / h
        return lower, main, upper

    def nodal_from_gradient(self, w, Z):
        """Nodal f_z from the face gradients Z (fields stacked in front), stencil of
        :meth:`node_gradient`: the face behind the flow where w > 0, ahead otherwise
        ('upwind'), or their mean ('centred'); one-sided at the walls."""
        out = np.empty(Z.shape[:-1] + (self.n,), dtype=Z.dtype)
        if self.transport == "upwind":
            out[..., 1:-1] = np.where(np.real(w[1:-1]) > 0, Z[..., :-1], Z[..., 1:])
        else:
            out[..., 1:-1] = 0.5 * (Z[..., :-1] + Z[..., 1:])
        out[..., 0] = Z[..., 0]
        out[..., -1] = Z[..., -1]
        return out

    def nodal_gradient(self, w, *fields):
        """f_z at nodes for each field f, stencil of :meth:`node_gradient` (side set by w)."""
        return list(self.nodal_from_gradient(w, self.gradient(np.stack(fields))))

    def face_jacobian_to_nodes(self, aL, aR):
        """Diagonals (lower, main, upper) of Div applied to a face quantity q_{i+1/2} whose
        derivatives w.r.t. its left and right node values are aL, aR (length N-1)."""
        n = self.n
        lower, main, upper = np.zeros(n), np.zeros(n), np.zeros(n)
        main[:-1] += aL
        upper[:-1] += aR
        lower[1:] -= aL
        main[1:] -= aR
        V = self.weights
        return lower / V, main / V, upper / V

    def mass_flux_face_derivatives(self, phi, w):
        """((dF/dphi_L, dF/dphi_R), (dF/dw_L, dF/dw_R)) of the face fluxes F_{i+1/2}."""
        wf = 0.5 * (w[1:] + w[:-1])
        if self.transport == "upwind":
            left = (wf >= 0).astype(float)
            phis = np.where(wf >= 0, phi[:-1], phi[1:])
            dphi = (wf * left, wf * (1 - left))
        else:
            phis = 0.5 * (phi[1:] + phi[:-1])
            dphi = (0.5 * wf, 0.5 * wf)
        return dphi, (0.5 * phis, 0.5 * phis)

    # -- the same operators as sparse matrices (Jacobian) -----------------------------------
    def mass_flux_jac(self, phi, w):
        """(dF/dphi, dF/dw) as sparse (N-1) x N matrices."""
        n = self.n
        (pL, pR), (wL, wR) = self.mass_flux_face_derivatives(phi, w)
        return (sp.diags([pL, pR], [0, 1], shape=(n - 1, n), format="csr"),
                sp.diags([wL, wR], [0, 1], shape=(n - 1, n), format="csr"))

    def advect_jac(self, w, f):
        """(d(w f_z)/dw, d(w f_z)/df) as sparse N x N matrices."""
        lo, mi, up = self.node_gradient(w)
        Gn = sp.diags([lo[1:], mi, up[:-1]], [-1, 0, 1], format="csr")
        return sp.diags(Gn @ f).tocsr(), (sp.diags(w) @ Gn).tocsr()
