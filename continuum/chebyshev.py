"""Chebyshev collocation on Gauss-Lobatto points (the paper's spectral scheme).

Nodes z_j = H (1 - cos(pi j/(N-1)))/2, j = 0..N-1, both walls included; D is the
collocation differentiation matrix (Trefethen 2000, ``cheb``, diagonal by negative row
sums), mapped to [0, H]. Stresses are evaluated at the nodes from ``D u``, ``D w`` and
differentiated with D again.

**phi transport**: phi carries no boundary condition; (3.1) is collocated at every node,
walls included, in the conservative form ``phi_t = -D (phi w)``. With the Clenshaw-Curtis
weights q (exact for polynomials of degree <= N-1), ``q^T D f = f(H) - f(0)``, so the
discrete mass ``q^T phi`` is conserved to round-off because w = 0 at the walls. The
advective terms ``w u_z``, ``w w_z`` are collocated as ``w * (D u)``.

The same class interface as :class:`continuum.fd.FDGrid`; the operators are dense.
"""

from __future__ import annotations

import numpy as np


def cheb(n: int):
    """Gauss-Lobatto points x_j = cos(pi j/(n-1)) and differentiation matrix (Trefethen 2000)."""
    N = n - 1
    x = np.cos(np.pi * np.arange(n) / N)
    c = np.ones(n)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n)
    dX = x[:, None] - x[None, :]
    D = np.outer(c, 1 / c) / (dX + np.eye(n))
    D -= np.diag(D.sum(axis=1))                          # negative-sum trick: D @ 1 = 0
    return x, D


def clenshaw_curtis_weights(n: int):
    """Quadrature weights on the Gauss-Lobatto points of [-1, 1] (Trefethen 2000, clencurt)."""
    N = n - 1
    theta = np.pi * np.arange(n) / N
    w = np.zeros(n)
    v = np.ones(N - 1)
    ii = np.arange(1, N)
    if N % 2 == 0:
        w[0] = w[-1] = 1.0 / (N * N - 1)
        for k in range(1, N // 2):
            v -= 2 * np.cos(2 * k * theta[ii]) / (4 * k * k - 1)
        v -= np.cos(N * theta[ii]) / (N * N - 1)
    else:
        w[0] = w[-1] = 1.0 / (N * N)
        for k in range(1, (N - 1) // 2 + 1):
            v -= 2 * np.cos(2 * k * theta[ii]) / (4 * k * k - 1)
    w[ii] = 2 * v / N
    return w


class ChebyshevGrid:
    dense = True
    transport = "collocation"

    def __init__(self, H: float, nz: int, transport: str | None = None):
        self.H, self.n = float(H), int(nz)
        x, Dx = cheb(self.n)
        self.z = self.H * (1 - x) / 2           # increasing from 0 to H
        self.D = -(2 / self.H) * Dx             # d/dz = -(2/H) d/dx
        self.weights = clenshaw_curtis_weights(self.n) * self.H / 2
        self.stress_z = self.z
        self.stress_weights = self.weights
        eye = np.eye(self.n)
        self.A, self.G, self.Div = eye, self.D, self.D

    def at_stress_points(self, phi, u, w):
        u_z, w_z = self.gradient(np.stack((u, w)))
        return phi, u_z, w_z

    def to_stress_points(self, phi):
        return phi

    def gradient(self, f):
        """D f along the last axis (fields stacked in front)."""
        return f @ self.D.T

    def div(self, F):
        return F @ self.D.T

    def nodal_from_gradient(self, w, Z):
        return Z

    def mass_flux(self, phi, w):
        return phi * w

    def mass_flux_jac(self, phi, w):
        return np.diag(w), np.diag(phi)

    def advect_jac(self, w, f):
        return np.diag(self.D @ f), w[:, None] * self.D
