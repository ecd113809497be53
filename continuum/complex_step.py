"""Exact sparse Jacobians by the complex step on groups of columns that share no row.

A right-hand side whose row at position x reads the unknowns within ``reach`` of x (nodes
at i, faces at i + 1/2) has columns floor(2 reach) + 1 positions apart touching disjoint
rows, so one complex evaluation rhs(y + i h e_group) gives every derivative of a group:
Im/h, exact to round-off (h = 1e-30, no cancellation). Per field, columns by floor(x) mod
that spacing: with the default ``REACH`` = 2 (spacing 5), 20 evaluations for
four fields whatever the grid; the face-field models of the shear cell, whose stencils
reach one node spacing (:attr:`continuum.face_field.FaceFieldModel.reach`), 12. On a ring
(the periodic cell) the positions past the last multiple of the spacing get a group each,
so that no two members of a group meet across the wrap. :func:`entries` gives every entry
of the pattern (the band CVODE factorises), :func:`jacobian` the non-zero ones (CSC).
Used by :class:`continuum.face_field.FaceFieldModel` and
:class:`continuum.forced_cell.ForcedCellModel`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

CSTEP = 1e-30
REACH = 2.0


def colouring(pos, field, period: float | None = None, reach: float = REACH):
    """(groups, rows): the column groups (same field, floor(2 reach) + 1 or more apart, on
    the line or on a ring of ``period``) and, per group, each row's column within
    ``reach`` (or -1)."""
    group = int(np.floor(2 * reach)) + 1
    cell = np.floor(pos).astype(int)
    cls = cell % group
    if period is not None:
        full = group * (int(period) // group)
        cls = np.where(cell < full, cls, group + cell - full)
    key = field * (2 * group) + cls
    groups = [np.flatnonzero(key == k) for k in np.unique(key)]
    rows = []
    for cols in groups:     # for each row, the group's column within reach (or -1)
        d = np.abs(pos[:, None] - pos[cols][None, :])
        if period is not None:
            d = np.minimum(d, period - d)
        near = np.argmin(d, axis=1)
        ok = d[np.arange(len(pos)), near] <= reach
        rows.append(np.where(ok, cols[near], -1))
    return groups, rows


def entries(rhs, y, groups, rows):
    """(rows, columns, values) of every entry of the colouring's pattern, zeros included,
    from one complex evaluation of ``rhs`` per group (the band CVODE factorises)."""
    y = np.asarray(y, float)
    R, C, V = [], [], []
    for cols, col_of_row in zip(groups, rows):
        yc = y.astype(complex)
        yc[cols] += 1j * CSTEP
        d = rhs(yc).imag / CSTEP
        r = np.flatnonzero(col_of_row >= 0)
        R.append(r)
        C.append(col_of_row[r])
        V.append(d[r])
    return np.concatenate(R), np.concatenate(C), np.concatenate(V)


def jacobian(rhs, y, groups, rows):
    """The Jacobian (CSC, its non-zero entries) of ``rhs(y)`` from one complex evaluation
    per group."""
    r, c, v = entries(rhs, y, groups, rows)
    nz = v != 0
    return sp.csc_matrix((v[nz], (r[nz], c[nz])), shape=(np.size(y),) * 2)


def pattern(rows):
    """(rows, columns) of the structural non-zeros the colouring assumes."""
    r = np.concatenate([np.flatnonzero(c >= 0) for c in rows])
    c = np.concatenate([c[c >= 0] for c in rows])
    return r, c


def sparsity(rows, size: int):
    """The structural non-zeros the colouring assumes (CSC of ones)."""
    r, c = pattern(rows)
    return sp.csc_matrix((np.ones(r.size), (r, c)), shape=(size, size))
