"""Reading real LAMMPS dumps through MDAnalysis: coordinates, box, extra columns, stress."""

import math
import subprocess

import numpy as np
import pytest

from compare.cg.coarse_grain import bin_fields
from compare.cg.dump_reader import dump_columns, read_dump

from dem.lammps_env import launcher

LMP = launcher().command(1)  # LAMMPS is a dependency: no LAMMPS is a failure, not a skip

COLS = "id type radius mass x y vx vy omegaz c_stress[1] c_stress[2] c_stress[4]"


def write_dump(tmp_path, name, cols=COLS, ylo=-3.0, tilt=1.5, steps=2):
    """Two pressed disks (+ a free one) in a tilted 2-D box, sheared by fix deform.

    No time integration: the atoms stay where they were created, so their positions are
    known; the per-atom stress is that of LAMMPS.
    """
    path = tmp_path / name
    deck = tmp_path / f"in.{name}"
    deck.write_text(f"""
units lj
dimension 2
atom_style sphere
boundary p p p
region box prism 0 10 {ylo} {ylo + 6} -0.5 0.5 {tilt} 0 0
create_box 1 box
create_atoms 1 single 3.0 {ylo + 2.95} 0
create_atoms 1 single 3.9 {ylo + 3.05} 0
create_atoms 1 single 7.0 {ylo + 5.7} 0
set atom * diameter 1.0
set atom * density 1.0
pair_style gran/hooke/history 10000 NULL 0 NULL 0.4 0
pair_coeff * *
comm_modify vel yes
velocity all set 0.3 0.2 0
fix 2d all enforce2d
fix def all deform 1 xy erate 0.1 remap v
compute td all temp/deform
compute stress all stress/atom td
dump d all custom 1 {path} {cols}
dump_modify d format float %.15g
run {steps}
""")
    subprocess.run([*LMP, "-in", str(deck), "-screen", "none", "-log", "none"], check=True,
                   cwd=tmp_path)
    x = np.array([[3.0, ylo + 2.95], [3.9, ylo + 3.05], [7.0, ylo + 5.7]])
    return path, x


def test_mdanalysis_reads_lammps_dump_origin_box_columns(tmp_path):
    path, x = write_dump(tmp_path, "d.dump")
    f = read_dump(path)
    assert f.n_frames == 3 and f.n_particles == 3
    np.testing.assert_array_equal(f.time, [0, 1, 2])  # steps, without dt
    np.testing.assert_allclose(f.lx, 10.0) and np.testing.assert_allclose(f.ly, 6.0)
    # MDAnalysis translated y by ylo = -3 (float32 positions)
    np.testing.assert_allclose(f.y[-1], x[:, 1] + 3.0, atol=1e-5)
    np.testing.assert_allclose(f.vx[0], 0.3) and np.testing.assert_allclose(f.mass[0],
                                                                            math.pi / 6)


def test_contact_stress_from_lammps_matches_C1_by_hand(tmp_path):
    path, _ = write_dump(tmp_path, "d.dump")
    f = read_dump(path, V0=0.1 * 6.0)  # V0 = erate * ly
    rij = np.array([0.9, 0.1])
    dist = np.linalg.norm(rij)
    force = 1e4 * (1.0 - dist) * rij / dist
    p = bin_fields(f, bin_height=6.0, method="centre")  # one bin: the whole cell
    # frame at step 1 (bias active): contact stress -(r (x) f)/A from the two pressed disks
    expect = -np.array([rij[0] * force[0], rij[1] * force[1], rij[0] * force[1]]) / 60.0
    np.testing.assert_allclose(p.sigma_contact[1, 0], expect, rtol=1e-9)


def test_dump_without_z_column_reads_the_same(tmp_path):
    path, _ = write_dump(tmp_path, "d.dump", cols=COLS.replace(" y ", " y z "))
    path2, _ = write_dump(tmp_path, "noz.dump")
    assert "z" in dump_columns(path) and "z" not in dump_columns(path2)
    a, b = read_dump(path), read_dump(path2)
    for name in ("y", "vx", "vy", "radius", "mass", "stress"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12)


def test_missing_columns_are_named(tmp_path):
    path, _ = write_dump(tmp_path, "bad.dump", cols="id type x y z vx vy")
    with pytest.raises(ValueError, match="radius"):
        read_dump(path)


def test_mdanalysis_does_not_wrap_atoms_outside_the_box_and_binning_does(tmp_path):
    # hand-written in LAMMPS's exact format: one atom 0.1 below ylo (not yet remapped)
    text = """ITEM: TIMESTEP
100
ITEM: NUMBER OF ATOMS
2
ITEM: BOX BOUNDS xy xz yz pp pp pp
-0.5 10 -0.5
2 12 0
-0.5 0.5 0
ITEM: ATOMS id type radius mass x y vx vy omegaz c_stress[1] c_stress[2] c_stress[4]
2 1 0.5 0.785398 4 7 0.5 0 0 0 0 0
1 1 0.5 0.785398 3 1.9 -0.01 0 0 0 0 0
"""
    path = tmp_path / "out.dump"
    path.write_text(text)
    f = read_dump(path, V0=1.0)
    np.testing.assert_allclose(f.y[0], [-0.1, 5.0], atol=1e-6)  # sorted by id, y - ylo
    np.testing.assert_allclose(f.lx, 10.0) and np.testing.assert_allclose(f.ly, 10.0)
    p = bin_fields(f, bin_height=2.0)
    assert p.u[0, -1] == pytest.approx(0.99, abs=1e-6)  # the image at the top: vx + V0
    assert (p.phi[0] * 20.0).sum() == pytest.approx(2 * math.pi * 0.25, rel=1e-6)
