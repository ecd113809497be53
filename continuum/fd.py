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

Every operator exists twice: applied by slicing (the right-hand side, fast) and as a
``scipy.sparse`` matrix (the Jacobian); the upwind choice is frozen at the current state.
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
        h = self.h
        return 0.5 * (phi[1:] + phi[:-1]), (u[1:] - u[:-1]) / h, (w[1:] - w[:-1]) / h

    def div(self, F):
        out = np.empty(self.n, dtype=F.dtype)
        out[1:-1] = (F[1:] - F[:-1]) / self.h
        out[0] = F[0] / (self.h / 2)
        out[-1] = -F[-1] / (self.h / 2)
        return out

    def mass_flux(self, phi, w):
        """Face fluxes F_{i+1/2} = phi* w_f of (3.1) in conservative form."""
        wf = 0.5 * (w[1:] + w[:-1])
        if self.transport == "upwind":
            phis = np.where(wf >= 0, phi[:-1], phi[1:])
        else:
            phis = 0.5 * (phi[1:] + phi[:-1])
        return phis * wf

    def advect(self, w, f):
        """w f_z at nodes (upwind or centred); wall rows are unused (w = 0 there)."""
        h = self.h
        g = np.empty(self.n, dtype=np.result_type(w, f))
        if self.transport == "upwind":
            back = np.empty_like(g)
            fwd = np.empty_like(g)
            back[1:] = (f[1:] - f[:-1]) / h
            back[0] = (f[1] - f[0]) / h
            fwd[:-1] = back[1:]
            fwd[-1] = back[-1]
            g = np.where(w > 0, back, fwd)
        else:
            g[1:-1] = (f[2:] - f[:-2]) / (2 * h)
            g[0] = (f[1] - f[0]) / h
            g[-1] = (f[-1] - f[-2]) / h
        return w * g

    # -- the same operators as sparse matrices (Jacobian) -----------------------------------
    def mass_flux_jac(self, phi, w):
        """(dF/dphi, dF/dw) as sparse (N-1) x N matrices."""
        wf = 0.5 * (w[1:] + w[:-1])
        n = self.n
        if self.transport == "upwind":
            left = (wf >= 0).astype(float)
            P = sp.diags([left, 1 - left], [0, 1], shape=(n - 1, n))
            phis = np.where(wf >= 0, phi[:-1], phi[1:])
        else:
            P = self.A
            phis = 0.5 * (phi[1:] + phi[:-1])
        return (sp.diags(wf) @ P).tocsr(), (sp.diags(phis) @ self.A).tocsr()

    def advect_jac(self, w, f):
        """(d(w f_z)/dw, d(w f_z)/df) as sparse N x N matrices."""
        n, h = self.n, self.h
        if self.transport == "upwind":
            pos = (w > 0).astype(float)       # backward difference where w > 0, else forward
            main = (2 * pos - 1) / h
            lower = -pos[1:] / h
            upper = (1 - pos[:-1]) / h
        else:
            main = np.zeros(n)
            lower = np.full(n - 1, -1 / (2 * h))
            upper = np.full(n - 1, 1 / (2 * h))
        main[0], upper[0] = -1 / h, 1 / h      # one-sided at the walls, as in advect()
        main[-1], lower[-1] = 1 / h, -1 / h
        Gn = sp.diags([lower, main, upper], [-1, 0, 1], shape=(n, n), format="csr")
        fz = Gn @ f
        return sp.diags(fz).tocsr(), (sp.diags(w) @ Gn).tocsr()
