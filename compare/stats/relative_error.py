"""Relative errors between DEM (ensemble mean) and continuum profiles (section 6, fig. 8).

The metric (stated in every report):

* the continuum profile is **averaged over each DEM bin** (exact integral of its piecewise
  linear interpolant over the bin, divided by the bin height) -- the DEM value is a bin
  average too, so point values at bin centres would add a spurious O(h^2 f'') difference;
* at each output time and for each field, ``max_err`` = max over bins of
  |DEM - continuum| / scale and ``rms_err`` = sqrt(mean over bins of (DEM - continuum)^2) /
  scale, with scale = V0 for u and w and phi0 for phi;
* the paper's claim (< 2.5 %, sec. 6) is checked against the largest ``max_err`` over
  fields and times.

Times are matched within the DEM time step (DEM frames are written at the timestep
nearest to each of the case's output times); a DEM time the continuum did not reach
(blow-up) is reported as missing, never extrapolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compare.cg.coarse_grain import bin_edges, match_times

def bin_average(z, f, edges) -> np.ndarray:
    """Average over each bin [edges[k], edges[k+1]] of the piecewise linear f(z).

    ``f`` may have leading axes (e.g. time): shape ``(..., nz)`` -> ``(..., nbins)``.
    Bins must lie within [z[0], z[-1]] (to 1e-6 of its length; the ends are clipped).
    """
    z = np.asarray(z, float)
    f = np.asarray(f, float)
    edges = np.asarray(edges, float)
    tol = 1e-6 * (z[-1] - z[0])  # DEM box heights come through float32 (MDAnalysis)
    if edges[0] < z[0] - tol or edges[-1] > z[-1] + tol:
        raise ValueError(f"bins [{edges[0]}, {edges[-1]}] outside the grid [{z[0]}, {z[-1]}]")
    dz = np.diff(z)
    cum = np.concatenate([np.zeros(f.shape[:-1] + (1,)),
                          np.cumsum(0.5 * (f[..., 1:] + f[..., :-1]) * dz, axis=-1)], axis=-1)
    e = np.clip(edges, z[0], z[-1])
    i = np.clip(np.searchsorted(z, e, side="right") - 1, 0, len(z) - 2)
    s = e - z[i]
    slope = (f[..., i + 1] - f[..., i]) / dz[i]
    F = cum[..., i] + f[..., i] * s + 0.5 * slope * s * s  # integral from z[0] to e
    return np.diff(F, axis=-1) / np.diff(edges)


@dataclass
class ErrorTable:
    """Errors per field and time: ``max_err[field]``, ``rms_err[field]`` arrays (nt,)."""

    t: np.ndarray
    max_err: dict
    rms_err: dict
    scales: dict
    missing_times: list

    @property
    def worst(self) -> tuple[float, str, float]:
        """(largest max_err over fields and times, its field, its time)."""
        best = (-1.0, "", float("nan"))
        for name, e in self.max_err.items():
            if e.size and np.nanmax(e) > best[0]:
                k = int(np.nanargmax(e))
                best = (float(e[k]), name, float(self.t[k]))
        return best

    def rows(self) -> list[dict]:
        out = []
        for k, t in enumerate(self.t):
            row = {"t": float(t)}
            for name in self.max_err:
                row[f"{name}_max"] = float(self.max_err[name][k])
                row[f"{name}_rms"] = float(self.rms_err[name][k])
            out.append(row)
        return out

    def markdown(self) -> str:
        names = list(self.max_err)
        head = "| t | " + " | ".join(f"{n} max | {n} rms" for n in names) + " |"
        sep = "|---|" + "---|---|" * len(names)
        lines = [head, sep]
        for r in self.rows():
            cells = " | ".join(f"{100 * r[f'{n}_max']:.2f} % | {100 * r[f'{n}_rms']:.2f} %"
                               for n in names)
            lines.append(f"| {r['t']:g} | {cells} |")
        return "\n".join(lines)

    def csv(self) -> str:
        rows = self.rows()
        keys = list(rows[0]) if rows else ["t"]
        return "\n".join([",".join(keys)] + [",".join(f"{r[k]:.6g}" for k in keys)
                                             for r in rows]) + "\n"


def relative_errors(dem_z, dem_t, dem_fields: dict, cont_z, cont_t, cont_fields: dict, *,
                    bin_height: float, phi0: float, V0: float = 1.0,
                    fields=("phi", "u", "w"), time_tol: float = 1e-9) -> ErrorTable:
    """Errors of the DEM bin fields ``(nt_dem, nb)`` against continuum profiles ``(nt, nz)``.

    ``time_tol``: absolute tolerance of the time matching; a DEM frame is written at the
    timestep nearest to an output time, so pass the DEM time step ``dt``.
    """
    edges = bin_edges(dem_z, bin_height)
    pairs, missing = match_times(dem_t, cont_t, time_tol)
    idem = [i for i, _ in pairs]
    icon = [j for _, j in pairs]
    scales = {"phi": phi0, "u": V0, "w": V0}
    mx, rms = {}, {}
    for name in fields:
        c = bin_average(cont_z, np.asarray(cont_fields[name])[icon], edges)
        d = np.asarray(dem_fields[name])[idem]
        diff = np.abs(d - c) / scales[name]
        mx[name] = diff.max(axis=1) if diff.size else np.zeros(0)
        rms[name] = np.sqrt(np.mean(diff ** 2, axis=1)) if diff.size else np.zeros(0)
    # labelled by the continuum's (the case's) output times: 10, not the DEM frame's 9.9999
    return ErrorTable(np.asarray(cont_t, float)[icon], mx, rms, {n: scales[n] for n in fields},
                      missing)
