"""Contact time of the linear spring-dashpot law (app. C) and the time-step check.

Two disks of masses m1, m2 (m = pi r^2 rho_*) in a head-on contact with spring kn and
dashpot eta_n (force per velocity) oscillate at omega = sqrt(kn/m_eff - (eta_n/(2 m_eff))^2),
m_eff = m1 m2/(m1 + m2); the contact lasts t_c = pi/omega. The integrator resolves a contact
only with many steps per t_c: :func:`check_time_step` asks dt <= t_c/STEPS_PER_CONTACT for
the pair with the shortest contact (the default dt = 3e-4 is about t_c/52 for two d = 0.8
disks), before LAMMPS starts, instead of LAMMPS losing atoms in every repeat.
"""

from __future__ import annotations

import itertools
import math

from icidr.case import CaseError

STEPS_PER_CONTACT = 20  # at least this many time steps per contact


def disk_mass(diameter: float, density: float) -> float:
    return math.pi * (diameter / 2) ** 2 * density


def contact_time(kn: float, eta_n: float, m1: float, m2: float) -> float:
    """t_c = pi/sqrt(kn/m_eff - (eta_n/(2 m_eff))^2); inf if the contact is overdamped."""
    m_eff = m1 * m2 / (m1 + m2)
    w2 = kn / m_eff - (eta_n / (2 * m_eff)) ** 2
    return math.pi / math.sqrt(w2) if w2 > 0 else math.inf


def pair_contact_times(case) -> dict[tuple[float, float], float]:
    """t_c of every pair of diameters of ``dem.diameters``."""
    d = case.dem
    return {(a, b): contact_time(d.kn, d.eta_n, disk_mass(a, d.density),
                                 disk_mass(b, d.density))
            for a, b in itertools.combinations_with_replacement(sorted(set(d.diameters)), 2)}


def shortest_contact(case) -> tuple[float, tuple[float, float]]:
    """(t_c, (d1, d2)) of the pair with the shortest contact (inf: some pair overdamped)."""
    tcs = pair_contact_times(case)
    over = [p for p, t in tcs.items() if not math.isfinite(t)]
    if over:
        return math.inf, over[0]
    pair = min(tcs, key=tcs.get)
    return tcs[pair], pair


def check_time_step(case) -> float:
    """Raise CaseError unless dem.dt <= t_c/20 for the shortest contact; return t_c/dt."""
    d = case.dem
    tc, (a, b) = shortest_contact(case)
    if not math.isfinite(tc):
        m1, m2 = disk_mass(a, d.density), disk_mass(b, d.density)
        eta_max = 2 * math.sqrt(d.kn * m1 * m2 / (m1 + m2))
        raise CaseError(f"dem.eta_n = {d.eta_n!r}: the contact of disks d = {a:g} and {b:g} "
                        "is overdamped ((eta_n/(2 m_eff))^2 >= kn/m_eff); allowed is eta_n < "
                        f"{eta_max:.4g}")
    limit = tc / STEPS_PER_CONTACT
    if d.dt > limit:
        raise CaseError(f"dem.dt = {d.dt!r}: allowed is 0 < dt <= {limit:.3g} (t_c/"
                        f"{STEPS_PER_CONTACT}; contact time t_c = pi/sqrt(kn/m_eff - "
                        f"(eta_n/(2 m_eff))^2) = {tc:.4g} for disks d = {a:g} and {b:g}, "
                        f"kn = {d.kn:g}, eta_n = {d.eta_n:g})")
    return tc / d.dt
