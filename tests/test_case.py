"""The case file: defaults are the paper's, bad input gets one clear message."""

import math

import numpy as np
import pytest

from icidr.case import CaseError, SCHEMA, load_case, packaged_case, to_toml
from icidr.initial import InitialField


def test_defaults_are_table_1_and_section_3():
    c = load_case()
    m = c.material
    assert (m.mu_s, m.mu_d, m.I0, m.phi_c, m.a) == (0.248, 0.588, 0.145, 0.817, 0.314)
    assert (c.cell.H, c.cell.phi0) == (30.0, 0.78)


def test_override_and_roundtrip(tmp_path):
    c = load_case(None, ["continuum.nz=47", "continuum.scheme=chebyshev", "cell.H=20"])
    assert c.continuum.nz == 47 and c.continuum.scheme == "chebyshev" and c.cell.H == 20.0
    f = tmp_path / "case.toml"
    f.write_text(c.to_toml())
    assert load_case(f).to_dict() == c.to_dict()


def test_include_merges_material_block(tmp_path):
    (tmp_path / "mat.toml").write_text(to_toml({"material": {"mu_s": 0.3}}))
    (tmp_path / "case.toml").write_text('include = "mat.toml"\n[cell]\nphi0 = 0.77\n')
    c = load_case(tmp_path / "case.toml")
    assert c.material.mu_s == 0.3 and c.cell.phi0 == 0.77 and c.material.mu_d == 0.588


@pytest.mark.parametrize("override, words", [
    ("cell.phi0=0.82", ["cell.phi0", "0.82", "phi_c"]),
    ("cell.H=0", ["cell.H", "0", "> 0"]),
    ("continuum.nz=3", ["continuum.nz", "3", ">= 5"]),
    ("continuum.nz=2.5", ["continuum.nz", "2.5", "integer"]),
    ("continuum.output_times=[0, 30]", ["continuum.output_times", "30", "t_end"]),
    ("continuum.rheology='mui'", ["continuum.rheology", "mui", "'muI'", "'icidr'"]),
    ("continuum.bogus=1", ["continuum.bogus", "allowed keys", "nz"]),
    ("dem.n_particles=901", ["dem.n_particles", "901", "multiple of 5"]),
])
def test_bad_case_names_key_value_and_allowed(override, words):
    with pytest.raises(CaseError) as e:
        load_case(None, [override])
    for w in words:
        assert w in str(e.value)


def test_unknown_section_in_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[materail]\nmu_s = 0.3\n")
    with pytest.raises(CaseError, match=r"unknown section \[materail\].*material"):
        load_case(f)


def test_every_key_is_documented():
    for section, keys in SCHEMA.items():
        for k, key in keys.items():
            assert key.doc, f"{section}.{k} has no doc"


def test_initial_fields_match_paper_formulas():
    H = 30.0
    z = np.linspace(0, H, 61)
    sine = InitialField("sine", H, 0.78, u_amplitude=0.16, w_amplitude=0.1)
    np.testing.assert_allclose(sine.u(z), z / H + 0.16 * np.sin(2 * np.pi * z / H))
    np.testing.assert_allclose(sine.w(z), -0.1 * np.sin(2 * np.pi * z / H))
    g = InitialField("gaussian_w", H, 0.78, eps=0.05)
    # (3.16c) at z = H/2 + 1/sqrt(2): the maximum eps/sqrt(2e)
    assert math.isclose(g.w(H / 2 + 2**-0.5), 0.05 / math.sqrt(2 * math.e))
    # (3.16) satisfies the walls only "within numerical precision"
    assert abs(g.w(0.0)) < 1e-90 and abs(g.w(H)) < 1e-90
    for f in (sine, g, InitialField("steady", H, 0.78)):
        assert f.u(0.0) == 0.0 and math.isclose(f.u(H), 1.0)
        np.testing.assert_array_equal(f.phi(z), 0.78)


def test_packaged_cases_load():
    for name in ("fig3_muI", "fig6_icidr", "fig7_icidr", "fig8_validate"):
        load_case(packaged_case(name))
    with pytest.raises(CaseError, match="available"):
        packaged_case("nope")


def test_the_docs_document_every_key_with_its_default():
    """The key table of docs/case-file.md is `icidr keys`: regenerate it when the schema
    changes."""
    from pathlib import Path

    from icidr.case import keys_markdown

    page = (Path(__file__).resolve().parents[1] / "docs" / "case-file.md").read_text()
    table = page.split("<!-- keys:begin -->\n", 1)[1].split("<!-- keys:end -->", 1)[0]
    assert table.strip() == keys_markdown().strip()


def test_retired_key_gives_a_clear_error(tmp_path):
    (tmp_path / "c.toml").write_text("[compare]\nfit_blocks = 5\n")
    with pytest.raises(CaseError, match="fit_blocks is no longer used.*autocorrelation"):
        load_case(tmp_path / "c.toml")
    with pytest.raises(CaseError, match="fit_blocks is no longer used"):
        load_case(None, ["compare.fit_blocks=3"])
