r"""Deflated Newton for the steady problem: find steady states distinct from those already known.

Deflation (Farrell, Birkisson & Funke, 2015; the method of FEniCS defcon).
With known solutions ``r_1 .. r_k`` of ``F(u) = 0`` the *deflated* residual

.. math::  G(u) = M(u)\,F(u), \qquad
           M(u) = \prod_i \Big(\frac{1}{\|u - r_i\|^p} + s\Big)                   \qquad (D1)

has the same roots as ``F`` except the ``r_i`` (there ``M -> inf`` faster
than ``F -> 0``), so Newton on ``G`` from the same start cannot return to a
known state.  Newton's matrix of ``G`` is ``M J + F (dM/du)^T``, a rank-one
update of ``M J``; by Sherman-Morrison the deflated step is the *undeflated*
step ``du = -J^{-1} F`` times one number,

.. math::  du_G = \tau\,du, \qquad \tau = \frac{1}{1 - M^{-1}\,dM/du\cdot du}.    \qquad (D2)

So deflation needs no new linear algebra: :class:`DeflatedSolver` is the
bordered SNES of :class:`~fegran.steady.solver.SteadySolver` (every preset,
the bound ``z >= 1``, MPI) with a line-search *pre-check* that scales SNES's
direction by ``tau`` (PETSc's direction is ``y = J^{-1} F = -du``).  A
backtracking search on the undeflated ``||F||`` fights the deflation (measured:
it stops at the first step), so a solve tries, from the same start, the
line searches of :data:`STRATEGIES` in turn: full deflated steps
(``basic``), PETSc's ``l2`` search and half steps.  Which one works depends
on the start (measured, 16 x 6 per unit, the strip deflated, starts
strip + A mode 1 with A = 0.1, 0.3, 1, 3: at Delta = 2 full steps find the
states; at Delta = 3 full steps converge from none of the four, ``l2`` from
two and half steps from three, to different states).

The norm.  ``u`` is the density ``n = 1/z`` (the cluster, ``z ~ 1``, and the
gas, ``z ~ 100``, then weigh alike), in the lumped L2 norm of the reference
square, relative to the known state:

.. math::  \|u - r_i\| = \Big(\sum_j W_j (1/z_j - 1/r_{ij})^2\Big)^{1/2} \Big/ \Big(\sum_j W_j r_{ij}^{-2}\Big)^{1/2}   \qquad (D3)

(mesh-independent; 1 means "as different as the state is large").  The
multiplier ``lam`` is not deflated: it is a function of ``z`` at a solution
(F40), so two states with equal ``z`` are the same state.  Defaults ``p = 2,
s = 1`` (defcon's).

A converged SNES iterate is accepted only if it is a solution of ``F`` (the
undeflated SNES test) *and* at distance (D3) above ``same_tol`` from every
known state; otherwise :class:`~fegran.base.errors.ConvergenceError` (near a known root ``F`` is
small too, and SNES's absolute test can fire before deflation pushes away).
"""
from __future__ import annotations

import logging
import math
from typing import Dict, List, Optional

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fegran.base.errors import ConvergenceError, ParameterError
from fegran.steady.solver import SolveResult, SteadySolver

log = logging.getLogger("fegran.continuation")

#: SNES options of the deflated solves (over the SteadySolver defaults), tried in this order from one start
STRATEGIES: List[Dict[str, object]] = [
    {"snes_linesearch_type": "basic", "snes_max_it": 60},
    {"snes_linesearch_type": "l2", "snes_max_it": 60},
    {"snes_linesearch_type": "basic", "snes_linesearch_damping": 0.5, "snes_max_it": 120},
]


class DeflationOperator:
    """``M(u)`` of (D1) in the norm (D3) over the owned z dofs; ``tau`` of (D2).  Collective."""

    def __init__(self, comm: MPI.Comm, weights: np.ndarray, power: float = 2.0, shift: float = 1.0):
        if not (math.isfinite(power) and power > 0):
            raise ParameterError("power", power, "> 0")
        if not (math.isfinite(shift) and shift >= 0):
            raise ParameterError("shift", shift, ">= 0")
        self.comm, self.W = comm, np.asarray(weights, dtype=float)
        self.p, self.s = float(power), float(shift)
        self.roots: List[np.ndarray] = []         # densities 1/r_i (owned)
        self.scales: List[float] = []             # sum W / r_i^2

    def _sum(self, a: np.ndarray) -> float:
        return self.comm.allreduce(float(np.sum(a)), op=MPI.SUM)

    def add(self, z: np.ndarray) -> None:
        n = 1.0 / np.asarray(z, dtype=float)
        self.roots.append(n)
        self.scales.append(self._sum(self.W * n * n))

    def distance(self, z: np.ndarray, i: int) -> float:
        """(D3) between the state ``z`` and the i-th known state."""
        d = 1.0 / z - self.roots[i]
        return math.sqrt(self._sum(self.W * d * d) / self.scales[i])

    def distances(self, z: np.ndarray) -> List[float]:
        return [self.distance(z, i) for i in range(len(self.roots))]

    def tau(self, z: np.ndarray, du: np.ndarray) -> float:
        """(D2): the factor of the undeflated update ``du`` (owned z part) at the state ``z``."""
        if not self.roots:
            return 1.0
        g = 0.0                                  # M^{-1} dM/du . du = sum_i (dm_i . du)/m_i
        dn = -du / z**2                          # d(1/z) = -dz/z^2
        for n_r, sc in zip(self.roots, self.scales):
            d = 1.0 / z - n_r
            d2 = self._sum(self.W * d * d) / sc
            dd2 = 2.0 * self._sum(self.W * d * dn) / sc           # d(||.||^2) . du
            m = d2 ** (-0.5 * self.p) + self.s
            dm = -0.5 * self.p * d2 ** (-0.5 * self.p - 1.0) * dd2
            g += dm / m
        t = 1.0 / (1.0 - g)
        return t if math.isfinite(t) else 1.0


class DeflatedSolver:
    """The bordered SNES of :class:`~fegran.steady.solver.SteadySolver` with the deflation (D1)-(D2) of the known states.

    ``weights``: lumped mass of the owned z dofs (the norm D3); ``same_tol``:
    a converged state closer than this (D3) to a known one is rejected.
    """

    def __init__(self, problem, weights: np.ndarray, preset: str = "lu", options: Optional[Dict[str, object]] = None,
                 power: float = 2.0, shift: float = 1.0, same_tol: float = 1e-6,
                 strategies: Optional[List[Dict[str, object]]] = None):
        self.problem = problem
        self.solvers: List[SteadySolver] = []
        for strat in strategies or STRATEGIES:
            opts = dict(strat)
            opts.update(options or {})
            sv = SteadySolver(problem, preset, opts)        # prefix fegran_: the user's options apply (and win)
            sv.snes.setLineSearchPreCheck(self._precheck)
            self.solvers.append(sv)
        self.n = problem.V.dofmap.index_map.size_local
        self.op = DeflationOperator(problem.comm, weights, power, shift)
        self.same_tol = float(same_tol)
        self.taus: List[float] = []
        self.strategy: Optional[int] = None       #: index of the strategy of the last success

    def add(self, z: np.ndarray) -> None:
        """Deflate the state with owned z dofs ``z``."""
        self.op.add(np.array(z[: self.n], dtype=float))

    def _precheck(self, x: PETSc.Vec, y: PETSc.Vec, *args) -> None:
        z = x.array_r[: self.n]
        tau = self.op.tau(z, -y.array_r[: self.n])
        self.taus.append(tau)
        y.scale(tau)

    def solve(self, failure_name: str = "failed_deflated") -> SolveResult:
        """Deflated Newton from the problem's current state; ConvergenceError if it fails or finds a known state."""
        p = self.problem
        z0, lam0 = p.z.x.array.copy(), p.lam
        errors: List[str] = []
        history: List[float] = []
        for k, sv in enumerate(self.solvers):
            p.z.x.array[:] = z0
            p.lam = lam0
            self.taus = []
            try:
                res = sv.solve(failure_name)
            except ConvergenceError as e:
                errors.append(str(e).split(" residual history")[0])
                history = e.history
                continue
            d = self.op.distances(p.z.x.array[: self.n])
            if d and min(d) < self.same_tol:          # SNES's test fired next to a known state
                errors.append(f"returned known state {int(np.argmin(d))} (distance {min(d):.2e})")
                history = res.history
                continue
            self.strategy = k
            return res
        p.z.x.array[:] = z0
        p.lam = lam0
        raise ConvergenceError("deflated Newton failed with every line search: " + "; ".join(errors),
                               history=history)

    def destroy(self) -> None:
        for sv in self.solvers:
            sv.destroy()
