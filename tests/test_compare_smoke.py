"""compare's smoke checks on the frames can fail: synthetic data with known answers."""

import json
from dataclasses import replace

import numpy as np

from compare.cg.coarse_grain import bin_fields
from compare.cg.frames import Frame, stack
from compare.jobs.chain_check import (check_chain, first_frame_mismatch, frame_problems, linearity,
                           profile_problems, steady_profile)
from dem.smoke import smoke_case
from icidr.initial import InitialField

H = 10.0
CASE = smoke_case()


def _frame(rng, u_of_y, w_of_y, n=2000, noise=0.03, t=0.0):
    y = rng.uniform(0, H, n)
    return Frame(y=y, x=rng.uniform(0, 20, n), mass=rng.choice([0.5, 0.8, 1.1], n),
                 radius=np.full(n, 0.5), vx=u_of_y(y) + noise * rng.standard_normal(n),
                 vy=w_of_y(y) + noise * rng.standard_normal(n),
                 stress=rng.normal(size=(n, 3)), lx=20.0, ly=H, time=t)


def _profiles(frames):
    return bin_fields(stack(frames), bin_height=CASE.compare.bin_height,
                      method=CASE.compare.phi_method)


def test_linear_profile_passes_and_plug_flow_fails():
    rng = np.random.default_rng(1)
    lin = _profiles([_frame(rng, lambda y: y / H, np.zeros_like) for _ in range(40)])
    chi2, p, slope = linearity(*steady_profile(lin))
    assert p > 1e-3 and abs(slope * H - 1) < 0.05
    assert profile_problems(lin, H)[0] == []
    # shear localised at the Lees-Edwards boundary: flat interior
    plug = _profiles([_frame(rng, lambda y: 0.5 + 0.0 * y + 0.4 * np.tanh((y - 5) / 0.5) * (
        np.abs(y - 5) > 4), np.zeros_like) for _ in range(40)])
    chi2, p, slope = linearity(*steady_profile(plug))
    assert p < 1e-6
    problems, stats = profile_problems(plug, H)
    assert len(problems) == 1 and "not linear within noise" in problems[0]
    assert stats["p"] == p


def test_first_frame_check_tells_the_field_apart():
    f = InitialField.from_case(CASE)
    rng = np.random.default_rng(2)
    good = _frame(rng, f.u, f.w)
    bad = _frame(rng, lambda y: y / H, np.zeros_like)  # the field was not imposed
    assert max(first_frame_mismatch(CASE, good).values()) < 4
    assert max(first_frame_mismatch(CASE, bad).values()) > 10
    # centre slabs, as dem.replace_bin_height (the replacement's own bins)
    kw = {"bin_height": CASE.dem.replace_bin_height, "method": "centre"}
    assert max(first_frame_mismatch(CASE, good, **kw).values()) < 4
    assert max(first_frame_mismatch(CASE, bad, **kw).values()) > 10


def test_frame_check_finds_a_missing_atom_and_a_non_finite_stress():
    rng = np.random.default_rng(4)
    frames = stack([_frame(rng, lambda y: y / H, np.zeros_like, n=100, t=0.5 * k)
                    for k in range(3)])
    assert frame_problems(frames, 100, [0.0, 0.5, 1.0], 0.01) == []
    assert frame_problems(frames, 101) == ["frames hold 100 atoms, expected 101"]
    assert frame_problems(frames, 100, [0.0, 0.5, 1.0, 1.5], 0.01) == [
        "3 frames read, run.json lists 4 (a frame without all 100 atoms?)"]
    assert frame_problems(frames, 100, [0.0, 0.5, 1.5], 0.01) != []
    s = frames.stress.copy()
    s[1, 7, 2] = np.nan
    problems = frame_problems(replace(frames, stress=s), 100)
    assert problems == ["frame at t = 0.5: non-finite per-atom stress"]


def _write_dump(path, frames_atoms, steps, L=20.0):
    """A LAMMPS ``dump custom`` text file (orthogonal box) of the given per-frame atoms."""
    out = []
    for step, atoms in zip(steps, frames_atoms):
        out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(atoms)),
                "ITEM: BOX BOUNDS xy xz yz pp pp pp", f"0 {L} 0", f"0 {H} 0", "-0.5 0.5 0",
                "ITEM: ATOMS id type radius mass x y vx vy omegaz c_stress[1] c_stress[2] "
                "c_stress[4]"]
        out += [" ".join(f"{v:.10g}" for v in a) for a in atoms]
    path.write_text("\n".join(out) + "\n")


def test_chain_finds_a_frame_without_all_atoms(tmp_path):
    """A frame missing an atom in a real dump file (the reader must not hide it)."""
    n = 40
    case = CASE.replace({"dem.n_particles": n})
    rng = np.random.default_rng(5)
    dt, step0 = case.dem.dt, 1000
    steps = [step0 + 50 * k for k in range(8)]

    def atoms():
        y = rng.uniform(0, H, n)
        return [[i + 1, 1, 0.5, 0.785398, rng.uniform(0, 20), y[i], y[i] / H, 0, 0,
                 -1.0, -1.0, 0.1] for i in range(n)]

    def problems(drop_from):
        rdir = tmp_path / "run" / "repeat_000"
        rdir.mkdir(parents=True, exist_ok=True)
        fr = [atoms() for _ in steps]
        for k in range(drop_from, len(fr)):
            fr[k] = fr[k][:-1]  # atom n is gone from this frame on
        _write_dump(rdir / "steady.dump", fr, steps)
        (rdir / "run.json").write_text(json.dumps({
            "status": "finished", "dt": dt, "transient_t0_step": steps[-1],
            "stage_end_steps": {"prepare": step0},
            "dumps": {"steady": [[s, round((s - step0) * dt, 12)] for s in steps]}}))
        return [p for p in check_chain(tmp_path / "run", case) if "atoms" in p or
                "frames read" in p or "coarse-graining failed" in p]

    assert problems(len(steps)) == []  # all atoms in every frame
    for k in (0, 3, len(steps) - 1):
        assert problems(k), k
