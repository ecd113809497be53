"""Numerical linear stability of the 1-D shear cell (appendix A) for any rheology.

For a frozen base state (phi, u_z, w_z, w) the highest-order linearisation (A 2) of

    phi_t = -(phi w)_z,   u_t = T_z/phi - w u_z,   w_t = S_z/phi - w w_z

has, for normal modes exp(i xi z + lambda t) (A 3), the symbol (A 4)

    A(xi) = [[-i w xi,            0,                     -i phi xi          ],
             [ i T_phi xi/phi,   -T_uz xi^2/phi - i w xi, -T_wz xi^2/phi      ],
             [ i S_phi xi/phi,   -S_uz xi^2/phi,          -S_wz xi^2/phi - i w xi]],

i.e. a_1 = T_phi/phi, a_2 = S_phi/phi, Gamma = [[T_uz, T_wz], [S_uz, S_wz]]/phi (A 5), built
here from the rheology's own flux functions and their exact derivatives
(:meth:`continuum.rheology.Rheology.flux_derivatives`), not from the printed (A 10).
The model is ill-posed where Re lambda ~ Lambda xi^2 with Lambda > 0.
"""

from __future__ import annotations

import numpy as np

from continuum.rheology import Material, Rheology


def symbol(rheo: Rheology, phi, u_z, w_z, xi, w=0.0):
    """A(xi) of (A 4): array (..., n_xi, 3, 3) for base states broadcast over (...)."""
    phi, u_z, w_z, w = np.broadcast_arrays(*(np.asarray(x, float) for x in (phi, u_z, w_z, w)))
    _, _, dT, dS = rheo.flux_derivatives(phi, u_z, w_z)
    xi = np.asarray(xi, dtype=float)
    sh = phi.shape + xi.shape
    x = xi.reshape((1,) * phi.ndim + xi.shape)

    def b(v):
        return np.asarray(v)[(...,) + (None,) * xi.ndim]

    ph, ww = b(phi), b(w)
    A = np.zeros(sh + (3, 3), dtype=complex)
    A[..., 0, 0] = -1j * ww * x
    A[..., 0, 2] = -1j * ph * x
    A[..., 1, 0] = 1j * b(dT[0]) / ph * x
    A[..., 1, 1] = -b(dT[1]) / ph * x ** 2 - 1j * ww * x
    A[..., 1, 2] = -b(dT[2]) / ph * x ** 2
    A[..., 2, 0] = 1j * b(dS[0]) / ph * x
    A[..., 2, 1] = -b(dS[1]) / ph * x ** 2
    A[..., 2, 2] = -b(dS[2]) / ph * x ** 2 - 1j * ww * x
    return A


def growth_rate(rheo: Rheology, phi, u_z, w_z, xi, w=0.0):
    """max Re lambda(xi) over the three eigenvalues of A(xi); shape (..., n_xi)."""
    return np.linalg.eigvals(symbol(rheo, phi, u_z, w_z, xi, w)).real.max(axis=-1)


def leading_coefficient(rheo: Rheology, phi, u_z, w_z, xi_large: float = 1e4):
    """Lambda = lim Re lambda/xi^2, estimated at ``xi_large`` (Lambda > 0: ill-posed)."""
    return growth_rate(rheo, phi, u_z, w_z, np.array([xi_large]))[..., 0] / xi_large ** 2


def lambda_plus_mu_i(mat: Material, phi, u_z, w_z):
    """Closed form Lambda_+ (A 9), tr Gamma (A 12), det Gamma (A 13) for mu(I),Phi(I).

    The larger root of Lambda^2 + tr(Gamma) Lambda + det(Gamma) = 0 (A 8):
    Re lambda_+ ~ Lambda_+ xi^2, a cross-check of :func:`leading_coefficient`.
    """
    M, Psi = mat.M(phi), mat.Psi(phi)
    g = np.sqrt(u_z * u_z + w_z * w_z)
    tr = (3 * M * g - 2 * w_z) / (phi * Psi ** 2)
    det = 2 * M / (phi ** 2 * Psi ** 4) * g * (M * g - w_z)
    return 0.5 * (-tr + np.sqrt(tr * tr - 4 * det))


def stability_table(case, rheologies=("muI", "icidr"), xi=None, state=None):
    """chi and Lambda (and max Re lambda over ``xi``) per model, on the case's initial field
    or on ``state = (phi, u, w)`` given on the nodes of the case's grid (e.g. a run's
    profiles at one output time).

    Returns a dict of arrays on the stress points of the case's grid.
    """
    from continuum.grid import grid_from_case
    from continuum.rheology import RHEOLOGIES, chi
    from icidr.initial import InitialField

    g = grid_from_case(case)
    if state is None:
        f = InitialField.from_case(case)
        state = f.phi(g.z), f.u(g.z), f.w(g.z)
    phis, uz, wz = g.at_stress_points(*(np.asarray(x, dtype=float) for x in state))
    mat = Material.from_case(case)
    xi = np.logspace(0, 4, 41) if xi is None else np.asarray(xi)
    out = {"z": g.stress_z, "chi": chi(mat, phis, uz, wz), "xi": xi,
           "phi": phis, "u_z": uz, "w_z": wz, "I": mat.Psi(phis)}
    for name in rheologies:
        r = RHEOLOGIES[name](mat)
        out[f"Lambda_{name}"] = leading_coefficient(r, phis, uz, wz)
        out[f"growth_{name}"] = growth_rate(r, phis, uz, wz, xi)   # (n_points, n_xi)
    return out


def quasi_static_rate(rheo: Rheology, phi0: float, u_z: float) -> float:
    """Decay rate of phi perturbations of the steady state (3.10) when inertia is negligible.

    Linearising phi_t = -phi0 w_z with T and S uniform in z (momentum balance without
    inertia) gives, for every mean-free phi profile, phi'_t = lambda_qs phi' with
    lambda_qs = phi0 (T_uz S_phi - S_uz T_phi)/(T_uz S_wz - T_wz S_uz), independent of the
    wavenumber; the long-time relaxation of phi (and of u, slaved to it) is this slow.
    """
    _, _, dT, dS = rheo.flux_derivatives(np.array(phi0), np.array(u_z), np.array(0.0))
    (Tp, Tu, Tw), (Sp, Su, Sw) = dT, dS
    return float(phi0 * (Tu * Sp - Su * Tp) / (Tu * Sw - Tw * Su))
