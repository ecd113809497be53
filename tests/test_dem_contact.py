"""The contact law of appendix C in real LAMMPS: masses of disks, restitution e = 0.9, inertia."""

import numpy as np
import pytest

from icidr.case import load_case
from dem.deck import pair_coeff
from dem.lammps_env import new_lammps


def _two_disks(case, v_rel=1.0, offset=0.0, friction=True):
    lmp = new_lammps()
    cmds = [
        "units lj", "dimension 2", "atom_style sphere", "boundary p p p",
        "region box block -10 10 -10 10 -0.5 0.5", "create_box 1 box",
        "create_atoms 1 single -0.51 0.0 0.0", f"create_atoms 1 single 0.51 {offset} 0.0",
        "set type 1 diameter 1.0", f"set type 1 density/disc {case.dem.density}",
        "comm_modify vel yes", "neighbor 0.2 bin", "pair_style granular",
        pair_coeff(case, friction=friction), "fix integ all nve/sphere disc",
        "fix twod all enforce2d", f"timestep {case.dem.dt}",
        f"velocity all set {v_rel / 2} 0 0 units box", "group g2 id 2",
        f"velocity g2 set {-v_rel / 2} 0 0 units box",
    ]
    for c in cmds:
        lmp.command(c)
    return lmp


def test_disk_mass_is_pi_over_4():
    lmp = _two_disks(load_case())
    m = lmp.numpy.extract_atom("rmass")[:2].copy()  # a view dies with lmp.close()
    lmp.close()
    np.testing.assert_allclose(m, np.pi / 4, rtol=1e-12)


@pytest.mark.parametrize("v_rel", [0.1, 1.0])
def test_head_on_restitution_is_0_9(v_rel):
    """e = exp(-pi gamma/(2 omega)) = 0.900 for eta_n = 4.2, kn = 1e4, m_eff = pi/8 (ERRATA)."""
    lmp = _two_disks(load_case(), v_rel)
    lmp.command("run 3000")  # approach <= 0.2 time units, contact ~66 steps
    v = lmp.numpy.extract_atom("v")[:2, 0].copy()
    ids = lmp.numpy.extract_atom("id")[:2].copy()
    lmp.close()
    v = v[np.argsort(ids)]
    e = (v[1] - v[0]) / v_rel
    assert e == pytest.approx(0.90, abs=0.01)


def test_oblique_contact_spins_disks_with_disk_inertia():
    """A grazing frictional contact transfers angular momentum: sum of L conserved with I = m r^2/2."""
    case = load_case()
    lmp = _two_disks(case, v_rel=1.0, offset=0.5)
    lmp.command("run 2000")
    om = lmp.numpy.extract_atom("omega")[:2, 2].copy()
    x = lmp.numpy.extract_atom("x")[:2, :2].copy()
    v = lmp.numpy.extract_atom("v")[:2, :2].copy()
    m = lmp.numpy.extract_atom("rmass")[:2].copy()
    lmp.close()
    assert np.all(np.abs(om) > 1e-3)  # friction acted
    L_orb = np.sum(m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0]))
    L_spin = np.sum(0.5 * m * 0.25 * om)  # I = m r^2/2 with r = 0.5
    L0 = m[1] * (0.51 * 0.0 - 0.5 * (-0.5))  # disk 2 at (0.51, 0.5) moving at (-0.5, 0)
    assert L_orb + L_spin == pytest.approx(L0, rel=1e-6)
