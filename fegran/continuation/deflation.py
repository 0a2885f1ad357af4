"""Deflated Newton for the steady problem: find steady states distinct from those already known.

The deflated residual (D1) of Farrell, Birkisson & Funke (defcon's method), applied as the
Sherman-Morrison scaling (D2) of each Newton step in a SNES line-search pre-check on the bordered
system of :class:`~fegran.steady.solver.SteadySolver` (every preset, the bound ``z >= 1``, MPI), in the
density norm (D3); the line searches tried in turn and the acceptance test are in docs/states.md,
section 3.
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
