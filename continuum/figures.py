"""Figures 2, 3, 4a, 4b, 6 and 7 of the paper from the packaged cases, in the paper's layout.

:func:`make_figures` runs what it needs (cached as NetCDF under ``out_dir/runs``, so a
rerun only redraws), writes PNGs and returns the numbers it measured (t* of figure 4a
against the paper's 0.01052, the t*-versus-Nz table, the time of the |w|max peak of
figure 7, the Nz = 47 vs 201 differences, ...).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.signal import argrelmax

from continuum.convergence import sample
from continuum.io import solve_cached
from continuum.rheology import Material, chi
from icidr.case import load_case, packaged_case
from icidr.initial import InitialField

T_STAR_PAPER = 0.01052  # fig. 4a


def _case(name, *overrides):
    return load_case(packaged_case(name), list(overrides))


def _plt():
    import matplotlib.pyplot as plt

    return plt


def chi_profile(case, n: int = 3001):
    """z and chi (A 18) of the case's initial field on a fine grid (figs 2d, 7d)."""
    f = InitialField.from_case(case)
    z = np.linspace(0, case.cell.H, n)
    u_z, w_z = np.gradient(f.u(z), z), np.gradient(f.w(z), z)
    return z, chi(Material.from_case(case), f.phi(z), u_z, w_z)


def _ic_panels(axes, case, title):
    """u, w, phi of the initial field and chi (A 18): figure 2."""
    f = InitialField.from_case(case)
    z, x = chi_profile(case)
    for ax, data, lab in zip(axes, (f.u(z), f.w(z), f.phi(z), x),
                             ("u", "w", r"$\phi$", r"$\chi$")):
        ax.plot(data, z, "k")
        ax.set_xlabel(lab)
        ax.set_ylabel("z")
    axes[3].axvline(0, color="grey", lw=0.5)
    axes[3].set_xlim(-2, 4)
    axes[0].set_title(title, loc="left", fontsize=9)
    return z, x


def _snapshots(ax, sol, field, times, style, label=None, **kw):
    for i, t in enumerate(times):
        k = int(np.argmin(np.abs(sol.t - t)))
        if k >= len(sol.t) or abs(sol.t[k] - t) > 1e-9:
            continue
        ax.plot(getattr(sol, field)[k], sol.z, style, label=label if i == 0 else None,
                color=f"C{i}", **kw)


def _save(plt, fig, path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def make_figures(out_dir, *, quick: bool = False, progress=None) -> dict:
    """Regenerate figures 2, 3, 4a, 4b, 6, 7 as PNGs in ``out_dir``; return key numbers."""
    plt = _plt()
    out = Path(out_dir)

    def run(name, case):
        return solve_cached(case, out / "runs" / f"{name}.nc", progress=progress, log=None)

    res: dict = {}
    res.update(figure_2(plt, out))
    res.update(figures_3_4a(plt, out, run))
    res.update(figure_4b(plt, out, run, quick))
    t_end = 10.0 if quick else 20.0
    res.update(figure_icidr(plt, out, run, 6, "fig6_icidr", ("w",), t_end))
    res.update(figure_icidr(plt, out, run, 7, "fig7_icidr", ("u", "w", "phi"), t_end))
    return res


def figure_2(plt, out: Path) -> dict:
    """Figure 2: the initial condition (3.16) of fig3_muI and chi (A 18)."""
    c3 = _case("fig3_muI")
    fig, ax = plt.subplots(1, 4, figsize=(11, 3.6), sharey=True)
    z, x = _ic_panels(ax, c3, f"IC (3.16), phi0 = {c3.cell.phi0:g}, eps = "
                              f"{c3.initial.eps:g}, H = {c3.cell.H:g}")
    return {"fig2": _save(plt, fig, out / "fig2.png"),
            "fig2_chi_positive_range": [float(z[x > 0].min()), float(z[x > 0].max())]}


def figures_3_4a(plt, out: Path, run) -> dict:
    """Figures 3 and 4a: mu(I),Phi(I) from (3.16), FD and Chebyshev at Nz = 201 and 47."""
    res: dict = {}
    fine = ["continuum.t_end=0.5", "continuum.n_outputs=501"]
    mu_runs = {
        ("fd", 201): run("muI_fd_201", _case("fig3_muI", "continuum.scheme=fd", *fine)),
        ("chebyshev", 201): run("muI_cheb_201", _case("fig3_muI", *fine)),
        ("fd", 47): run("muI_fd_47", _case("fig3_muI", "continuum.scheme=fd",
                                           "continuum.nz=47", *fine)),
        ("chebyshev", 47): run("muI_cheb_47", _case("fig3_muI", "continuum.nz=47", *fine)),
    }
    fig, ax = plt.subplots(1, 3, figsize=(11, 4), sharey=True)
    for a, key, title in zip(ax, [("fd", 201), ("chebyshev", 201), ("fd", 47)],
                             ["(a) FD, Nz = 201", "(b) Chebyshev, Nz = 201",
                              "(c) FD, Nz = 47"]):
        s = mu_runs[key]
        a.plot(s.w[0], s.z, "k--", lw=1)
        last = len(s.t) - 1
        for j, k in enumerate(np.unique(np.linspace(0, last, 5).astype(int))[1:]):
            a.plot(s.w[k], s.z, color=f"C{j}", label=f"t = {s.t[k]:.4g}")
        a.set_title(title + (f"; fails at t* = {s.t_end:.5g}" if s.status == "blew_up"
                             else ""), fontsize=9)
        a.set_xlabel("w")
        a.legend(fontsize=7)
    ax[0].set_ylabel("z")
    res["fig3"] = _save(plt, fig, out / "fig3.png")

    fig, a = plt.subplots(figsize=(6, 4))
    for (scheme, nz), s in mu_runs.items():
        a.semilogy(s.t, s.diagnostics["w_max"], "-" if scheme == "chebyshev" else "--",
                   color="C3" if nz == 201 else "C0", label=f"{scheme} Nz = {nz}")
    cheb = mu_runs[("chebyshev", 201)]
    a.axvline(T_STAR_PAPER, color="grey", lw=0.8, label="paper t* = 0.01052")
    a.set_xscale("log")
    a.set_xlabel("t")
    a.set_ylabel("max |w|")
    a.legend(fontsize=8)
    a.set_title(f"(a) mu(I),Phi(I); Chebyshev Nz = 201 fails at t* = {cheb.t_end:.5g}",
                fontsize=9)
    res["fig4a"] = _save(plt, fig, out / "fig4a.png")
    res["fig4a_t_star"] = cheb.t_end if cheb.status == "blew_up" else None
    res["fig4a_t_star_paper"] = T_STAR_PAPER
    if cheb.status == "blew_up":
        res["fig4a_t_star_rel_err"] = abs(cheb.t_end - T_STAR_PAPER) / T_STAR_PAPER
    res["fig4a_status"] = {f"{k[0]}_{k[1]}": (s.status, s.t_end) for k, s in mu_runs.items()}
    return res


def figure_4b(plt, out: Path, run, quick: bool) -> dict:
    """Figure 4b: t* of Chebyshev mu(I),Phi(I) versus Nz (fig4b_sweep)."""
    sw = _case("fig4b_sweep")
    nzs = [61, 101, 151, 201] if quick else list(sw.continuum.nz_list)
    table = {}
    for nz in nzs:
        s = run(f"sweep_cheb_{nz:04d}", sw.replace({"continuum.nz": nz}))
        table[nz] = (s.status, s.t_end)
    fig, a = plt.subplots(figsize=(5, 4))
    bl = [(n, t) for n, (st, t) in table.items() if st == "blew_up"]
    if bl:
        a.plot(*zip(*bl), "ko-")
    a.plot([201], [T_STAR_PAPER], "r*", ms=10, label="paper, Nz = 201")
    a.set_xlabel("Nz")
    a.set_ylabel("t*")
    a.set_yscale("log")
    a.legend(fontsize=8)
    a.set_title("(b) Chebyshev mu(I),Phi(I): failure time vs Nz", fontsize=9)
    return {"fig4b": _save(plt, fig, out / "fig4b.png"),
            "fig4b_t_star": {n: (t if st == "blew_up" else None)
                             for n, (st, t) in table.items()}}


SNAPSHOTS = {6: [0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0],     # (3.16) relaxes fast
             7: [0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0]}


def figure_icidr(plt, out: Path, run, fig_no: int, name: str, fields, t_end: float) -> dict:
    """Figures 6 and 7: iCIDR, FD Nz = 47 (circles) and 201 (lines), snapshots of
    ``fields``, (fig. 7) chi at t = 0, and |w|max against t."""
    times = [t for t in SNAPSHOTS[fig_no] if t <= t_end]
    outs = sorted(set(times) | set(np.linspace(0, t_end, 201).round(10)))
    c = _case(name, f"continuum.t_end={t_end}",
              f"continuum.output_times={list(map(float, outs))}")
    s47 = run(f"{name}_fd_47", c.replace({"continuum.nz": 47}))
    s201 = run(f"{name}_fd_201", c.replace({"continuum.nz": 201}))
    ncols = len(fields) + (2 if fig_no == 7 else 1)
    fig, ax = plt.subplots(1, ncols, figsize=(3.2 * ncols, 4))
    for a, f in zip(ax, fields):
        _snapshots(a, s201, f, times, "-", "Nz = 201 (t = " +
                   ", ".join(f"{t:g}" for t in times) + ")")
        _snapshots(a, s47, f, times, "o", "Nz = 47", mfc="none", ms=3)
        a.set_xlabel(f)
        a.set_ylabel("z")
    ax[0].legend(fontsize=7)
    if fig_no == 7:
        z, x = chi_profile(c)
        ax[-2].plot(x, z, "k")
        ax[-2].axvline(0, color="grey", lw=0.5)
        ax[-2].set_xlim(-2, 4)
        ax[-2].set_xlabel(r"$\chi$ at t = 0")
    a = ax[-1]
    plot = a.semilogy if fig_no == 6 else a.plot
    plot(s201.t, s201.diagnostics["w_max"], "r-", label="Nz = 201")
    plot(s47.t[::4], s47.diagnostics["w_max"][::4], "bo", mfc="none", ms=3, label="Nz = 47")
    a.set_xlabel("t")
    a.set_ylabel("max |w|")
    a.legend(fontsize=7)
    fig.suptitle(f"Figure {fig_no}: iCIDR from IC "
                 f"{'(3.16)' if fig_no == 6 else '(5.7)'}, FD", fontsize=9)
    key = f"fig{fig_no}"
    res = {key: _save(plt, fig, out / f"{key}.png")}
    res[f"{key}_max_diff_47_vs_201"] = {
        f: float(np.max(np.abs(getattr(s47, f) - sample(s201, s47.z, f))))
        for f in ("phi", "u", "w")}
    res[f"{key}_status"] = (s47.status, s201.status)
    wm, t = s201.diagnostics["w_max"], s201.t
    res[f"{key}_w_max_local_max_t"] = [float(t[k]) for k in argrelmax(wm)[0]]
    res[f"{key}_w_max_end"] = float(wm[-1])
    return res
