r"""What fegran calls a cluster, and how it counts them (one definition for every layer).

Physically, a *cluster* is a dense, nearly close-packed region of the gas
held against the far wall x = 0 by the pressure of the hot gas driven from
x = 1.  Its signature along the wall is the *column density*

.. math::  \rho(y) = \int_0^1 n(x, y)\,dx, \qquad n = 1/z,

the number of particles (in units of the close-packed density) per unit
length of the wall at height ``y``; its mean over y is the area fraction f
(F60).  fegran counts the clusters as the local maxima of ``rho(y)``:

* the walls y = 0 and y = Delta are mirror planes of the problem (zero flux,
  F30), so ``rho`` is continued evenly across them and a maximum *at* a wall
  (a corner cluster) is a cluster;
* a maximum counts only if its prominence exceeds :data:`PROMINENCE` times
  the mean column density: a ripple of a few per cent is not a cluster;
* a laterally uniform profile (no prominent maximum) is the strip state: one
  cluster that spans the whole wall.  So the count is never 0, and the
  symmetry-broken state near the pitchfork (``|Y_c|`` small) is still one
  cluster, which has moved towards one corner.

Used by the time-dependent runs (:mod:`fegran.evolve`, ``n_clusters``) and by
the continuation (:mod:`fegran.continuation.driver`, ``clusters``).  This module is a
leaf: numpy and scipy only, no solver.
"""
from __future__ import annotations

from typing import List, Tuple

import numpy as np

#: a maximum of the column density is a cluster when its prominence exceeds this fraction of the mean
PROMINENCE = 0.1


def count_clusters(rho: np.ndarray, prominence: float = PROMINENCE) -> Tuple[int, np.ndarray]:
    """Number of clusters of the column density ``rho(y_j)`` on equally spaced ``y_j`` (j = 0..ny).

    Returns ``(count, indices of the peaks)``; ``count >= 1`` (a profile with
    no prominent peak is the strip, one cluster, and has no peak index).
    """
    from scipy.signal import find_peaks

    rho = np.asarray(rho, dtype=float)
    n = rho.size
    if n < 3:
        return 1, np.array([], dtype=int)
    ext = np.concatenate([rho[:0:-1], rho, rho[-2::-1]])      # mirror images across y = 0 and y = Delta
    peaks, _ = find_peaks(ext, prominence=prominence * float(np.mean(rho)))
    inside = peaks[(peaks >= n - 1) & (peaks <= 2 * n - 2)] - (n - 1)
    return max(1, int(inside.size)), inside


def column_density(x: np.ndarray, y: np.ndarray, n: np.ndarray, rel_tol: float = 1e-9) -> Tuple[np.ndarray, np.ndarray]:
    """``(y_lines, rho)``: the column density ``∫_0^1 n dx`` on every row of points with one y.

    ``x, y, n``: point coordinates and density values (e.g. the dofs of a
    Lagrange space on a mesh with rows of constant y, such as
    :func:`fegran.base.mesh.graded_box`).  Each row that spans ``0 <= x <= 1`` is
    integrated by the trapezoidal rule; rows that do not are skipped.
    """
    x, y, n = (np.asarray(a, dtype=float).ravel() for a in (x, y, n))
    scale = max(float(np.max(np.abs(y))) if y.size else 1.0, 1e-300)
    key = np.rint(y / (rel_tol * scale)).astype(np.int64)
    ys: List[float] = []
    rho: List[float] = []
    for k in np.unique(key):
        idx = np.flatnonzero(key == k)
        idx = idx[np.argsort(x[idx])]
        xs = x[idx]
        if idx.size < 2 or xs[0] > 1e-9 or xs[-1] < 1.0 - 1e-9:
            continue
        ys.append(float(np.mean(y[idx])))
        rho.append(float(np.sum(0.5 * (n[idx][1:] + n[idx][:-1]) * np.diff(xs))))
    return np.array(ys), np.array(rho)
