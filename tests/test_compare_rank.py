"""icidr rank end to end at tiny size (a 3-repeat small validate run, then rank on its stored
repeats: no LAMMPS rerun)."""

import csv
import json

from conftest import SMALL, copy_run, validate

from compare.jobs.rank import CSV_COLUMNS
from icidr.cli import main as icidr_main
from icidr.provenance import is_complete

THREE = [s for s in SMALL if not s.startswith("dem.repeats")] + ["dem.repeats=3"]


def test_icidr_rank_on_stored_repeats(tmp_path):
    d = tmp_path / "v"
    assert validate(d, "--set", "dem.repeats=3") in (0, 1)
    before = (d / "summary.json").read_bytes()
    args = ["rank", "fig8_validate", "--out", str(d), "--quiet", "--no-invert"]
    for s in THREE:
        args += ["--set", s]
    assert icidr_main(args) == 0
    assert is_complete(d) and (d / "summary.json").read_bytes() == before  # validate's, kept
    rows = list(csv.DictReader(open(d / "models.csv")))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [r["model"] for r in rows] == ["icidr"] + ["fluidity"] * 3 + ["temperature"] * 3
    assert float(rows[0]["delta_statistic"]) == 0.0
    # the iCIDR row is validate's own statistic: same repeats, same material, same grid
    v = json.loads((d / "models.json").read_text())
    val = json.loads(before)
    assert abs(v["rows"][0]["statistic"] - val["statistic"]) < 1e-6 * abs(val["statistic"])
    # a non-local row differs from iCIDR (the comparison can tell models apart)
    assert any(abs(float(r["delta_statistic"])) > 0 for r in rows[1:])


def test_icidr_rank_refuses_a_missing_directory(small_validate, tmp_path, capsys):
    d = copy_run(small_validate, tmp_path)
    assert icidr_main(["rank", "fig8_validate", "--out", str(d), "--quiet",
                       "--kolmogorov", str(tmp_path / "nope")]) == 2
    assert "--kolmogorov" in capsys.readouterr().err
