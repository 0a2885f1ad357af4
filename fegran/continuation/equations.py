"""The extra equations of the extended system, each a :class:`~fegran.steady.systems.BorderScalar` row of the bordered
Newton matrix: pseudo-arclength (A1) with the weighted inner product (A2), and the symmetry border (A4).
(The amplitude equation (A3) is :func:`fegran.steady.scalars.amplitude_scalar`.)
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from mpi4py import MPI

from fegran.steady.scalars import amplitude_scalar
from fegran.steady.systems import BorderScalar, BorderedSystem
from fegran.continuation.records import State


# --------------------------------------------------------------------------- the extra equations
class ArclengthEquation:
    """Equation (A1) for Delta as a :class:`~fegran.steady.systems.BorderScalar`: ``<t, x - x0>_W = ds``."""

    def __init__(self, problem, weights: np.ndarray, w_lam: float, w_delta: float = 1.0):
        self.problem = problem
        self.comm: MPI.Comm = problem.comm
        self.W = weights                      # owned: lumped int v_i dx deta / z_0^2 (A2)
        self.w_lam, self.w_delta = float(w_lam), float(w_delta)
        n = weights.size
        self.t = State(np.zeros(n), 0.0, 1.0)
        self.x0 = State(np.zeros(n), 0.0, problem.delta)
        self.ds = 0.0

    def dot(self, a: State, b: State) -> float:
        """The inner product (A2)."""
        zz = self.comm.allreduce(float(np.dot(self.W * a.z, b.z)), op=MPI.SUM)
        return zz + self.w_lam * a.lam * b.lam + self.w_delta * a.delta * b.delta

    def norm(self, a: State) -> float:
        return math.sqrt(max(self.dot(a, a), 0.0))

    def scalar(self) -> BorderScalar:
        p = self.problem
        n = self.W.size

        def set_delta(v: float) -> None:
            p.parameters["delta"].value = v          # no positivity check inside Newton

        def corner(system: BorderedSystem) -> np.ndarray:
            out = np.zeros(system.m)
            for k, s in enumerate(system.scalars):
                if s.name == "lam":
                    out[k] = self.w_lam * self.t.lam
                elif s.name == "delta":
                    out[k] = self.w_delta * self.t.delta
            return out

        def residual() -> float:
            dz = p.z.x.array[:n] - self.x0.z
            r = self.comm.allreduce(float(np.dot(self.W * self.t.z, dz)), op=MPI.SUM)
            return (r + self.w_lam * self.t.lam * (p.lam - self.x0.lam)
                    + self.w_delta * self.t.delta * (p.delta - self.x0.delta) - self.ds)

        return BorderScalar(
            name="delta",
            get=lambda: p.delta,
            set=set_delta,
            column=lambda system: system.owned_vector(p.lazy_form("dR_ddelta")),
            row=lambda system: self.W * self.t.z,
            corner=corner,
            residual=residual,
            var=p.var["delta"],
        )


class SymmetryEquation:
    r"""Keep a mirror-symmetric state symmetric where the Newton matrix is singular in the odd direction.

    Near the pitchfork the strip's Newton matrix ``K`` has an odd near-null
    vector, so a Newton step amplifies the round-off odd part of the
    residual by ``1/sigma`` and the line search stalls.  This scalar
    ``alpha`` borders ``K`` with an odd column ``b`` (the odd eigenvector
    away from the crossing) and the row of the equation ``Yc(z) = 0``:

    .. math::  \begin{pmatrix} K & b\\ \partial_z Y_c & 0\end{pmatrix}
               \begin{pmatrix}\delta z\\ \delta\alpha\end{pmatrix}
               = -\begin{pmatrix} (R, G)\\ Y_c\end{pmatrix}                   \qquad (A4)

    which is regular at the pitchfork (``b`` is not in the range of ``K``,
    ``dYc`` does not annihilate its null vector).  ``alpha`` does not enter
    the residual: it only absorbs the odd residual component (round-off for
    a symmetric state) instead of ``delta z``, so the iteration converges to
    the same solution of ``R = G = 0`` with ``Yc = 0``.

    ``row`` (owned entries of a linear functional ``c``, optional) replaces
    ``Yc`` by ``c . z = 0``: with ``b`` the mode of lateral index m and
    ``c = cos(m pi eta)`` (lumped), this keeps the strip free of mode m at the
    m-th pitchfork (:mod:`fegran.continuation.pitchforks`), where the mode is
    even for even m and ``Yc`` does not see it.
    """

    def __init__(self, problem, odd: np.ndarray, row: Optional[np.ndarray] = None):
        self.problem = problem
        self.c = None if row is None else np.asarray(row, dtype=float)
        self.alpha = 0.0
        self.b = odd / max(float(problem.comm.allreduce(np.max(np.abs(odd)) if odd.size else 0.0,
                                                        op=MPI.MAX)), 1e-300)

    def scalar(self) -> BorderScalar:
        p = self.problem
        if self.c is None:
            row, residual = amplitude_scalar(p, 0.0).row, p.Yc
        else:
            n = self.c.size
            row = lambda system: self.c                                            # noqa: E731
            residual = lambda: p.comm.allreduce(float(np.dot(self.c, p.z.x.array[:n])), op=MPI.SUM)  # noqa: E731
        return BorderScalar(
            name="alpha",
            get=lambda: self.alpha,
            set=lambda v: setattr(self, "alpha", float(v)),
            column=lambda system: self.b,
            row=row,
            corner=lambda system: np.zeros(system.m),
            residual=residual,
            var=None,
        )
