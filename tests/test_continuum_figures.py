"""`icidr figures` end to end (quick set): every PNG is written and the key numbers hold."""

import pytest

from continuum.figures import T_STAR_PAPER, make_figures


@pytest.mark.slow
def test_make_figures_quick(tmp_path):
    res = make_figures(tmp_path, quick=True)
    for k in ("fig2", "fig3", "fig4a", "fig4b", "fig6", "fig7"):
        assert (tmp_path / f"{k}.png").stat().st_size > 10_000
    assert abs(res["fig4a_t_star"] - T_STAR_PAPER) < 0.1 * T_STAR_PAPER
    ts = [t for t in res["fig4b_t_star"].values() if t is not None]
    assert ts == sorted(ts, reverse=True) and len(ts) >= 3
    assert res["fig4a_status"]["fd_47"][0] == "finished"
    assert len(res["fig7_w_max_local_max_t"]) == 1 and 2 < res["fig7_w_max_local_max_t"][0] < 4
    for f, tol in (("u", 2e-3), ("w", 2e-3), ("phi", 5e-3)):
        assert res["fig7_max_diff_47_vs_201"][f] < tol
    # a rerun redraws from the cached runs
    again = make_figures(tmp_path, quick=True)
    assert again["fig4a_t_star"] == res["fig4a_t_star"]
