"""Coarse-grained fields of the shear cell on bins across z, averaged over x (appendix C).

Fields per bin and frame: solids fraction phi, density rho, mass-weighted velocities u, w,
and the stress of (C 1) = contact part + kinetic part about the local mean flow, with the
pressure p = -(sxx + szz)/2 (2.3), the shear stress sxz, the deviatoric norm
||tau|| = sqrt(tr(tau^2)/2) (ERRATA note 1) and mu = ||tau||/p.

Conventions, stated once:

* z is LAMMPS y; bins are ``nb = round(H / bin_height)`` slabs of equal height H/nb, so
  the bins tile the cell exactly (the actual height is ``Profiles.bin_height``).
* phi: ``method="area"`` splits each disk between the slabs it overlaps by the exact
  circular-segment area (cumulative area below height t from the centre:
  ``r^2 acos(-t/r) + t sqrt(r^2 - t^2)``); ``method="centre"`` counts the whole disk in the
  slab of its centre. Mass, momentum and the per-atom stresses are split with the same
  weights, so u and w are mass-weighted means over the material inside the slab.
* Lees–Edwards: the slab index is taken modulo nb, so a disk straddling z = 0 (or H) puts
  the part outside the cell into the top (bottom) slab -- its periodic image -- with its
  x-velocity shifted by +V0 (-V0), the velocity of that image. Particles that LAMMPS has
  not yet remapped (y slightly outside [0, H)) are wrapped the same way first.
* Stress. The contact part is the per-atom virial of LAMMPS (``frames.contact_stress``:
  the dumped per-atom stress minus the kinetic term LAMMPS included, which is exact to the
  dump's precision), split between slabs like the mass: per-atom attribution, as in (C 1)
  where each contact's r f is shared by the two particles (not spread along the branch
  vector). The kinetic part is computed here, about the slab's own mean velocity (u, w):
  ``-(sum w m v v - M u u)/A``; (C 1) writes it about the imposed profile V0 z/H, which
  would count the transient's mean-flow deviation (u - z/H)^2 as stress. Both parts are
  returned separately (``sigma_contact``, ``sigma_kinetic``).
* Stress sign: Cauchy (tension positive), so p > 0 in compression and sxz > 0 for
  u_z > 0 in a sheared granular flow; (C 1) as printed is the negative (pressure tensor).

:func:`compare.kernel.kernel_fields` computes the same fields with a Gaussian or Lucy
kernel; both share one accumulation core (:func:`_accumulate`, :func:`_fields`), so each
formula exists once.
Everything is vectorised over particles and frames: pass a stacked :class:`Frame`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csc_matrix

from compare.frames import Frame, contact_stress

PHI_METHODS = ("area", "centre")


@dataclass
class Profiles:
    """Fields of shape ``(nf, nb)`` at heights ``z`` (nb,) and times ``t`` (nf,).

    ``sigma*`` are ``(nf, nb, 3)`` with components (sxx, szz, sxz), Cauchy convention.
    """

    z: np.ndarray
    t: np.ndarray
    phi: np.ndarray
    rho: np.ndarray
    u: np.ndarray
    w: np.ndarray
    sigma: np.ndarray
    sigma_contact: np.ndarray
    sigma_kinetic: np.ndarray
    method: str
    bin_height: float
    H: float

    @property
    def p(self) -> np.ndarray:
        """Pressure p = -(sxx + szz)/2, (2.3)."""
        return -0.5 * (self.sigma[..., 0] + self.sigma[..., 1])

    @property
    def shear_stress(self) -> np.ndarray:
        """sxz (= tau_xz)."""
        return self.sigma[..., 2]

    @property
    def tau_norm(self) -> np.ndarray:
        """||tau|| = sqrt(tr(tau^2)/2) = sqrt(((sxx - szz)/2)^2 + sxz^2) (ERRATA 1)."""
        return np.hypot(0.5 * (self.sigma[..., 0] - self.sigma[..., 1]), self.sigma[..., 2])

    @property
    def mu(self) -> np.ndarray:
        """Bulk friction mu = ||tau||/p."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.tau_norm / self.p

    FIELDS = ("phi", "u", "w", "p", "shear_stress", "mu")

    def field(self, name: str) -> np.ndarray:
        return getattr(self, name)


def n_bins(H: float, bin_height: float) -> int:
    """Number of equal slabs tiling [0, H) closest to the requested height."""
    return max(1, int(round(float(H) / float(bin_height))))


def _cumulative_area_fraction(t, r):
    """Fraction of a disk of radius r lying below height t above its centre (exact)."""
    s = np.clip(t / r, -1.0, 1.0)
    return (np.arccos(-s) + s * np.sqrt(1.0 - s * s)) * (1.0 / np.pi)


def _wrap(frame: Frame):
    """y in [0, H) and vx of the matching Lees–Edwards image (shape (nf, N))."""
    y = np.asarray(frame.y, float)
    vx = np.asarray(frame.vx, float)
    ly = np.asarray(frame.ly, float)[:, None]
    if y.size and (y.min() < 0 or np.any(y >= ly)):
        n = np.floor(y / ly)
        y = y - n * ly
        vx = vx - n * frame.V0
    return y, vx


def _bin_entries(y, r, h, method):
    """Per slab offset: (slab index, weight), arrays ``(nf, N)``; the index is unwrapped
    (may be < 0 or >= nb) and the weight ``None`` for 1.

    ``area``: the disk overlaps at most ``k = ceil(2 r_max/h) + 1`` slabs from
    ``j0 = floor((y - r)/h)``; the weights are differences of the cumulative area fraction at
    the interior slab edges.
    """
    if method == "centre":
        return [(np.floor(y / h).astype(np.int64), None)]
    if method != "area":
        raise ValueError(f"phi method {method!r}: allowed {', '.join(map(repr, PHI_METHODS))}")
    j0 = np.floor((y - r) / h)
    j0i = j0.astype(np.int64)
    k_max = int(np.ceil(2.0 * np.max(r) / h)) + 1 if r.size else 1
    out, below = [], 0.0
    edge = j0 * h - y  # height of the slab edge below the disk, relative to its centre
    for k in range(k_max):  # offsets (1-3), not particles
        j = j0i + k if k else j0i
        if k == k_max - 1:
            out.append((j, 1.0 - below))
            break
        edge += h
        upto = _cumulative_area_fraction(edge, r)
        out.append((j, upto - below))
        below = upto
    return out


_NQ = 10  # area, mass, m vx, m vz, m vx vx, m vz vz, m vx vz, sc_xx, sc_zz, sc_xz


def _accumulate(frame: Frame, vx, entries, nb: int):
    """Weighted sums of the per-particle quantities into ``(nf, nb)`` targets.

    ``entries``: per offset, (unwrapped target index ``(nf, N)``, weight or ``None`` for 1).
    The image number ``floor(j/nb)`` wraps the index and shifts vx by ``-floor(j/nb) V0``
    (the velocity of that Lees–Edwards image); ``vx`` is that of the wrapped frame
    (:func:`_wrap`). All offsets form one sparse (targets x particles) matrix with k entries
    per column, applied to each quantity.
    """
    nf, N = np.shape(frame.y)
    n = nf * N
    k = len(entries)
    vz = np.asarray(frame.vy, float)
    m = np.asarray(frame.mass, float)
    r = np.asarray(frame.radius, float)
    q = np.empty((_NQ, nf, N))
    np.multiply(np.pi * r, r, out=q[0])
    q[1] = m
    np.multiply(m, vx, out=q[2])
    np.multiply(m, vz, out=q[3])
    np.multiply(q[2], vx, out=q[4])
    np.multiply(q[3], vz, out=q[5])
    np.multiply(q[2], vz, out=q[6])
    sc = contact_stress(frame)
    q[7:10] = 0.0 if sc is None else np.moveaxis(sc, -1, 0)
    q = q.reshape(_NQ, n)
    itype = np.int32 if nf * nb < 2 ** 31 else np.int64  # scipy's index type: no copy
    J = np.empty((n, k), itype)
    W = np.empty((n, k))
    for c, (j, wgt) in enumerate(entries):
        J[:, c] = j.ravel()
        W[:, c] = 1.0 if wgt is None else np.ravel(wgt)
    J = J.reshape(n * k)
    W = W.reshape(n * k)
    outside = np.flatnonzero((J < 0) | (J >= nb))
    img = np.floor_divide(J[outside], nb)
    J[outside] -= img * nb
    J.reshape(nf, N * k)[...] += (np.arange(nf, dtype=itype) * nb)[:, None]
    S = csc_matrix((W, J, np.arange(0, k * n + 1, k)), shape=(nf * nb, n))
    sums = np.stack([S @ qi for qi in q])
    if outside.size:  # entries that are Lees–Edwards images: vx -> vx + s
        s = -frame.V0 * img
        ww = W[outside]
        part = outside // k
        mi, pxi, pzi = q[1, part], q[2, part], q[3, part]
        jj = J[outside]
        for i, dq in ((2, mi * s), (4, 2 * s * pxi + mi * s * s), (6, s * pzi)):
            sums[i] += np.bincount(jj, ww * dq, minlength=nf * nb)
    return sums.reshape(_NQ, nf, nb)


def _fields(sums, volume, z, t, method, bin_height, H) -> Profiles:
    """Fields from the weighted sums; ``volume`` (nf,) is the target's area (or length)."""
    vol = np.asarray(volume, float)[:, None]
    A, M, px, pz, kxx, kzz, kxz, cxx, czz, cxz = sums
    with np.errstate(invalid="ignore", divide="ignore"):
        u = px / M
        w = pz / M
    uu = np.where(M > 0, u, 0.0)
    ww = np.where(M > 0, w, 0.0)
    sk = -np.stack([kxx - M * uu * uu, kzz - M * ww * ww, kxz - M * uu * ww], -1) / vol[..., None]
    scon = np.stack([cxx, czz, cxz], -1) / vol[..., None]
    return Profiles(z=z, t=np.asarray(t, float), phi=A / vol, rho=M / vol, u=u, w=w,
                    sigma=scon + sk, sigma_contact=scon, sigma_kinetic=sk, method=method,
                    bin_height=bin_height, H=H)


def _check_box(frame: Frame) -> float:
    """The common cell height of the frames (MDAnalysis keeps the box in float32, so
    heights that agree to 1e-5 are the same cell)."""
    ly = np.asarray(frame.ly, float)
    if np.ptp(ly) > 1e-5 * ly[0]:
        raise ValueError(f"frames with different cell heights ({ly.min()} .. {ly.max()}) "
                         "cannot be binned together")
    return float(np.mean(ly))


_CHUNK = 32768  # particles per chunk: keeps the temporaries in cache (2-3x faster)


def _chunks(f: Frame):
    """Sub-stacks of whole frames with about ``_CHUNK`` particles each."""
    step = max(1, _CHUNK // max(1, f.n_particles))
    for a in range(0, f.n_frames, step):
        yield f[a:a + step]


def _sums(f: Frame, nb: int, make_entries):
    parts = []
    for g in _chunks(f):
        y, vx = _wrap(g)
        parts.append(_accumulate(g, vx, make_entries(y, np.asarray(g.radius, float)), nb))
    return np.concatenate(parts, axis=1)


def bin_fields(frame: Frame, bin_height: float = 2.0, method: str = "area") -> Profiles:
    """Slab fields of one frame or a stack of frames (see the module docstring)."""
    if method not in PHI_METHODS:
        raise ValueError(f"phi method {method!r}: allowed {', '.join(map(repr, PHI_METHODS))}")
    f = frame.stacked()
    H = _check_box(f)
    nb = n_bins(H, bin_height)
    h = H / nb
    sums = _sums(f, nb, lambda y, r: _bin_entries(y, r, h, method))
    z = (np.arange(nb) + 0.5) * h
    return _fields(sums, np.asarray(f.lx, float) * h, z, f.time, method, h, H)


def shear_rate(profiles: Profiles) -> np.ndarray:
    """Measured shear rate per frame: least-squares slope of u(z) over the slabs."""
    z = profiles.z - profiles.z.mean()
    u = profiles.u
    return (u - u.mean(axis=-1, keepdims=True)) @ z / (z @ z)
