"""The stage table (dem/stages.py): one registration adds a DEM stage that the deck, the
identities, the schedule, resume and the outputs all follow (docs/ARCHITECTURE.md, "A DEM
stage"); run here with real LAMMPS at 100 disks."""

import importlib.util
import json

import pytest

from conftest import TINY_RUN
from dem import outputs, stages
from dem.deck import deck_text, schedule
from dem.identity import identities
from dem.lammps_env import Launcher
from dem.repeat import run_repeat
from dem.smoke import smoke_case

# A toy stage in its own module, as a user would write it: after the transient, friction on,
# no shear, 200 steps, a dump frame every 50 steps; it reads no key of its own.
TOY = '''
from dem.commands import _dump, _next_step_variable
from dem.stages import Stage, register


def steps(case, dt):
    return 200


def frames(case, first, last, dt):
    return range(first, last + 1, 50)


def commands(case, sch, seed):
    return ["compute stress all stress/atom NULL  # the dump's per-atom stress columns",
            *_next_step_variable("relax_next", sch.frames("relax")),
            *_dump("relax", "relax_next"),
            f"run {sch.stage_end['relax'] - sch.stage_start('relax')}",
            "undump relax"]


STAGE = register(Stage("relax", "transient", (), steps, commands, frames))
'''


@pytest.fixture
def toy_stage(tmp_path):
    path = tmp_path / "toy_stage.py"
    path.write_text(TOY)
    spec = importlib.util.spec_from_file_location("toy_stage", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    try:
        yield module.STAGE
    finally:
        stages.unregister("relax")
    assert stages.names() == ("prepare", "steady", "transient")


def test_the_table_is_the_deck():
    """Each stage of the table is a block of the deck: its label, the restart it reads and
    the files it writes."""
    case = smoke_case(TINY_RUN)
    text = deck_text(case, seed=1, ranks=1)
    for name in stages.names():
        st = stages.get(name)
        assert f"write_restart {name}.restart.part" in text
        if st.start is not None:
            assert f"label stage_{name}\nread_restart {st.start}.restart" in text
        assert (f"file {st.series}" in text) == st.sheared
        assert (f"dump {name} all custom 1 {st.dump}" in text) == (st.dump is not None)
    with pytest.raises(ValueError, match="already registered"):
        stages.register(stages.get("steady"))
    with pytest.raises(ValueError, match="not registered"):
        stages.register(stages.Stage("x", "nowhere", (), lambda c, dt: 1, lambda *a: []))


def test_a_toy_stage_in_its_own_module_runs_resumes_and_is_identified(toy_stage, tmp_path):
    case = smoke_case(TINY_RUN)
    sch = schedule(case)
    assert sch.stage_start("relax") == sch.transient_end
    assert sch.stage_end["relax"] == sch.transient_end + 200
    ids = identities(case, case.dem.seed)
    assert ids["relax"] == ids["transient"]  # cumulative through its start, no key of its own
    r = run_repeat(case, 0, tmp_path)
    assert r.ok, r.error
    rdir = r.dir
    assert all((rdir / f).exists() for f in toy_stage.writes)
    assert outputs.dump_steps(rdir / "relax.dump") == list(sch.frames("relax"))
    meta = json.loads((rdir / "run.json").read_text())
    assert meta["identity"]["relax"] == ids["relax"]
    assert meta["dumps"]["relax"][0] == [sch.stage_start("relax"), 0.0]
    assert meta["stage_end_steps"]["relax"] == sch.stage_end["relax"]
    # resume: only the missing stage runs, from the transient's restart
    transient = (rdir / "transient.dump").stat().st_mtime_ns
    (rdir / "relax.restart").unlink()
    r = run_repeat(case, 0, tmp_path)
    assert r.ok, r.error
    assert (rdir / "relax.restart").exists()
    assert (rdir / "transient.dump").stat().st_mtime_ns == transient
    assert json.loads((rdir / "run.json").read_text())["wall_seconds"].keys() == \
        {"prepare,steady,transient,relax", "relax"}
    # another transient (initial field) is rerun from the same steady state: the relax
    # stage that started from the old one goes with it (here LAMMPS fails: nothing runs)
    other = case.replace({"initial.u_amplitude": 0.08})
    r = run_repeat(other, 0, tmp_path, lau=Launcher(("false",), None))
    assert not r.ok
    assert not (rdir / "transient.restart").exists() and not (rdir / "relax.restart").exists()
    assert not (rdir / "relax.dump").exists() and (rdir / "steady.restart").exists()
