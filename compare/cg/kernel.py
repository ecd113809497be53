"""Kernel coarse-graining across z (MercuryCG-style), the second method beside the slabs.

Fields are averaged over x, so the coarse-graining function is 1-D in z: the x-average of
a 2-D Gaussian of standard deviation w is the 1-D Gaussian of the same w (MercuryCG: cut
at 3w, renormalised here so that it integrates to 1); the Lucy kernel is the 1-D Lucy
polynomial ``5/(4c) (1 + 3|s|/c)(1 - |s|/c)^3`` with cutoff c. Disks are points at their
centres. Each particle's kernel is renormalised on the grid (sum_k psi_k dz = 1), so the
grid fields conserve mass and momentum exactly (the kernel must span a few grid points). Fields, stress split and Lees–Edwards images are exactly those of
:mod:`compare.cg.coarse_grain` (same accumulation code).
"""

from __future__ import annotations

import numpy as np
from scipy.special import erf

from compare.cg.coarse_grain import Profiles, _check_box, _fields, _sums
from compare.cg.frames import Frame

KERNELS = ("gaussian", "lucy")


def _kernel_weights(s, width, kernel):
    """1-D kernel psi(s) (integral 1), MercuryCG-style: Gaussian std ``width`` cut at 3 width
    (renormalised), or Lucy with cutoff ``width``."""
    if kernel == "gaussian":
        c = 3.0 * width
        g = np.exp(-0.5 * (s / width) ** 2) / (np.sqrt(2 * np.pi) * width * erf(3 / np.sqrt(2)))
        return np.where(np.abs(s) < c, g, 0.0), c
    if kernel == "lucy":
        q = np.minimum(np.abs(s) / width, 1.0)
        return 5.0 / (4.0 * width) * (1 + 3 * q) * (1 - q) ** 3, width
    raise ValueError(f"kernel {kernel!r}: allowed {', '.join(map(repr, KERNELS))}")


def _kernel_entries(y, n, H, width, kernel):
    """Per grid offset: (grid index, psi) for z_k = (k + 1/2) H/n within the cutoff."""
    dz = H / n
    _, c = _kernel_weights(np.zeros(1), width, kernel)
    if c <= dz:
        raise ValueError(f"kernel cutoff {c:g} must exceed the grid spacing H/n = {dz:g}: "
                         "use a wider kernel or more points")
    k0 = np.ceil((y - c) / dz - 0.5)
    out = []
    total = np.zeros_like(y)
    for k in range(int(np.floor(2 * c / dz)) + 2):  # offsets, not particles
        j = k0 + k
        psi = _kernel_weights((j + 0.5) * dz - y, width, kernel)[0]
        total += psi
        out.append((j.astype(np.int64), psi))
    norm = 1.0 / (total * dz)  # discrete normalisation: sum_k psi_k dz = 1 exactly
    return [(j, psi * norm) for j, psi in out]


def kernel_fields(frame: Frame, n_points: int, width: float,
                  kernel: str = "gaussian") -> Profiles:
    """Kernel fields at z_k = (k + 1/2) H/n_points, k = 0..n_points-1 (periodic, LE images).

    psi is 1-D in z (the x-average of a 2-D Gaussian is a 1-D Gaussian); disks are points
    at their centres, so phi = sum A_i psi(z - z_i)/L. Same stress split as the bins.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel {kernel!r}: allowed {', '.join(map(repr, KERNELS))}")
    f = frame.stacked()
    H = _check_box(f)
    sums, _ = _sums(f, n_points, lambda y, r: _kernel_entries(y, n_points, H, width, kernel))
    z = (np.arange(n_points) + 0.5) * H / n_points
    return _fields(sums, np.asarray(f.lx, float), z, f.time, f"kernel:{kernel}:{width:g}",
                   H / n_points, H)
