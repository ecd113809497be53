"""Initial fields phi(z), u(z), w(z) of the shear cell, shared by the continuum and the DEM.

Dimensionless (3.12): z in grain diameters, velocities in units of the wall speed V0 = 1.
The continuum solver evaluates them on its grid; the DEM driver evaluates u and w at each
particle's height to impose the same field (section 6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class InitialField:
    """``kind`` is 'steady' (3.10), 'gaussian_w' (3.16) or 'sine' (5.7)."""

    kind: str
    H: float
    phi0: float
    eps: float = 0.05
    u_amplitude: float = 0.16
    w_amplitude: float = 0.1

    @classmethod
    def from_case(cls, case) -> "InitialField":
        i = case.initial
        return cls(i.kind, case.cell.H, case.cell.phi0, i.eps, i.u_amplitude, i.w_amplitude)

    def phi(self, z):
        """phi(z, 0) = phi0 for every kind: (3.10a), (3.16a), (5.7a)."""
        return np.full_like(np.asarray(z, dtype=float), self.phi0)

    def u(self, z):
        """u(z, 0) = z/H (3.10b, 3.16b), plus a-hat sin(2 pi z/H) for 'sine' (5.7b)."""
        z = np.asarray(z, dtype=float)
        u = z / self.H
        if self.kind == "sine":
            u = u + self.u_amplitude * np.sin(2 * np.pi * z / self.H)
        return u

    def w(self, z):
        """w(z, 0): 0 (3.10c); eps (z - H/2) exp(-(z - H/2)^2) (3.16c); -b-hat sin (5.7c)."""
        z = np.asarray(z, dtype=float)
        if self.kind == "steady":
            return np.zeros_like(z)
        if self.kind == "gaussian_w":
            s = z - self.H / 2
            return self.eps * s * np.exp(-s * s)
        if self.kind == "sine":
            return -self.w_amplitude * np.sin(2 * np.pi * z / self.H)
        raise ValueError(f"initial.kind = {self.kind!r}: allowed 'steady', 'gaussian_w', 'sine'")
