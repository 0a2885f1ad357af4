"""``SteadySolver``: PETSc SNES on the bordered Newton system of a steady problem (docs/steady.md).

The system is :class:`~fegran.steady.systems.BorderedSystem` (lam, and any extra scalars) or
:class:`~fegran.steady.systems.RealSpaceSystem`; the options are a preset of
:mod:`fegran.steady.presets` under a prefix, the user's PETSc options winning; the bound ``z >= 1`` is
a variational-inequality bound; a failed solve saves its last finite iterate and raises
:class:`~fegran.base.errors.ConvergenceError`.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fegran.base.errors import ConvergenceError, ParameterError
from fegran.base.io import write_state          # a leaf module (dolfinx/meshio only), used for the failure dump
from fegran.base.petsc_options import Options, snes_reason_name
from fegran.steady.bordered_amg import attach_border_pc
from fegran.steady.presets import PRESETS, SNES_DEFAULTS
from fegran.steady.scalars import multiplier_scalar
from fegran.steady.systems import BorderedSystem, BorderScalar, RealSpaceSystem, check_multiplier

log = logging.getLogger("fegran")


@dataclass
class SolveResult:
    """What a solve did (the state itself is in the problem)."""

    converged: bool
    reason: str
    iterations: int
    linear_iterations: int
    history: List[float] = field(default_factory=list)
    seconds: float = 0.0

    def as_dict(self) -> dict:
        return {"converged": self.converged, "snes_reason": self.reason, "snes_iterations": self.iterations,
                "ksp_iterations": self.linear_iterations, "residual_history": self.history,
                "seconds": self.seconds}


class SteadySolver:
    """PETSc SNES on the bordered system of a :class:`~fegran.steady.problem.SteadyProblem`.

    Parameters
    ----------
    problem
        The declarative problem (forms, ``z``, ``lam``).
    preset
        Key of :data:`~fegran.steady.presets.PRESETS` (``"lu"``, ``"gmres-gamg"``, ``"gmres-hypre"``).
    options
        Extra PETSc options (without prefix), e.g. ``{"snes_max_it": 1}``;
        they override the preset.  Options the *user* put into the PETSc
        database under ``prefix`` (command line, ``PETSC_OPTIONS``,
        ``fegran --petsc-options``) override both.
    prefix
        PETSc options prefix.
    bounds
        Enforce ``z >= 1`` (needs a ``vi*`` SNES type).
    failure_dir
        Where the last iterate of a failed solve is written (default None:
        not saved, so no stray temporary directories).
    extra_scalars
        More scalar unknowns with their equations (continuation: Delta).
    multiplier
        ``"border"`` (default): ``lam`` as a hand-bordered scalar
        (:class:`~fegran.steady.systems.BorderedSystem`); ``"real"``: ``lam`` in a real function
        space, blocks assembled by dolfinx (:class:`~fegran.steady.systems.RealSpaceSystem`; needs
        dolfinx >= 0.9 with scifem).
    """

    def __init__(self, problem, preset: str = "lu", options: Optional[Dict[str, object]] = None,
                 prefix: str = "fegran_", bounds: bool = True, failure_dir: Optional[str] = None,
                 extra_scalars: Sequence[BorderScalar] = (), multiplier: str = "border"):
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}; got {preset!r}")
        check_multiplier(multiplier)
        self.problem = problem
        self.prefix = prefix
        self.failure_dir = failure_dir
        self.multiplier = multiplier
        if multiplier == "real":
            if extra_scalars:
                raise ParameterError("multiplier", multiplier, "'border' when extra scalars are unknowns "
                                     "(continuation)")
            self.system = RealSpaceSystem(problem)
        else:
            self.system = BorderedSystem(problem, [multiplier_scalar(problem), *extra_scalars])
        self.extra_scalars = list(extra_scalars)

        opts = dict(SNES_DEFAULTS)
        opts.update(PRESETS[preset])
        opts.update({k: (None if v is None else str(v)) for k, v in (options or {}).items()})
        self.petsc = Options(prefix, opts)         # fegran's defaults; the user's database entries win
        self.options = self.petsc.effective

        comm = problem.comm
        snes = PETSc.SNES().create(comm)
        snes.setFunction(self.system.residual, self.system.F)
        snes.setJacobian(self.system.jacobian, self.system.A)
        self.petsc.configure(snes)
        attach_border_pc(snes.getKSP(), self)
        self.bounded = bounds and snes.getType().startswith("vi")
        if bounds and not self.bounded:
            log.warning("SNES type %s ignores the bound z >= 1 (use vinewtonrsls)", snes.getType())
        if self.bounded:
            self._xl = self.system.x.duplicate()
            self._xu = self.system.x.duplicate()
            n = self.system.n
            with self._xl as a:
                a[:n] = 1.0                       # close packing, z = n_c/n >= 1
                a[n:] = PETSc.NINFINITY
            self._xu.set(PETSc.INFINITY)
            snes.setVariableBounds(self._xl, self._xu)
        snes.setConvergenceHistory(reset=True)
        snes.setMonitor(self._monitor)
        self.snes = snes
        self._last_good = self.system.x.duplicate()

    def _monitor(self, snes, its: int, fnorm: float) -> None:
        """Keep a copy of the last iterate with finite residual and values (saved on failure)."""
        x = snes.getSolution()
        finite = math.isfinite(fnorm) and self.problem.comm.allreduce(bool(np.all(np.isfinite(x.array_r))),
                                                                      op=MPI.LAND)
        if finite:
            x.copy(self._last_good)
        log.debug("SNES %3d  |F| = %.6e", its, fnorm)

    def solve(self, failure_name: str = "failed_iterate") -> SolveResult:
        """Newton from the problem's current state; on success the problem holds the solution.

        Raises :class:`~fegran.base.errors.ConvergenceError` (with residual history and the path of
        the saved last finite iterate) when SNES does not converge.
        """
        sysm = self.system
        sysm.state_to_vec(sysm.x)
        sysm.x.copy(self._last_good)
        t0 = time.perf_counter()
        with self.petsc.active():                  # MUMPS and the border AMG read options during the solve
            self.snes.solve(None, sysm.x)
        seconds = time.perf_counter() - t0
        reason = self.snes.getConvergedReason()
        hist = [float(r) for r in self.snes.getConvergenceHistory()[0]]
        its = self.snes.getIterationNumber()
        lits = self.snes.getLinearSolveIterations()
        finite = self.problem.comm.allreduce(bool(np.all(np.isfinite(sysm.x.array_r))), op=MPI.LAND)
        if reason > 0 and finite:
            sysm.vec_to_state(sysm.x)
            return SolveResult(True, snes_reason_name(reason), its, lits, hist, seconds)
        # failure: back to the last finite iterate, save it, raise
        sysm.vec_to_state(self._last_good)
        path = self._save_failure(failure_name)
        raise ConvergenceError(f"SNES did not converge ({snes_reason_name(reason)}, {its} iterations)",
                               history=hist, path=path)

    def _save_failure(self, name: str) -> Optional[str]:
        d = self.failure_dir
        if d is None:                   # no output directory: nothing is left behind (the error says so)
            return None
        try:
            return str(write_state(Path(d) / f"{name}.xdmf", self.problem))
        except Exception as e:          # never mask the convergence failure by an I/O error
            log.warning("could not save the last iterate: %s", e)
            return None

    def destroy(self) -> None:
        """Free the PETSc objects now (the monitor closure otherwise keeps them alive until GC)."""
        self.snes.cancelMonitor()
        self.snes.destroy()
        self.system.A.destroy()

    @property
    def ksp_type(self) -> str:
        return self.snes.getKSP().getType()

    @property
    def pc_type(self) -> str:
        return self.snes.getKSP().getPC().getType()


def solve(problem, **kwargs) -> SolveResult:
    """One-shot convenience: ``SteadySolver(problem, **kwargs).solve()``."""
    return SteadySolver(problem, **kwargs).solve()


__all__ = ["SolveResult", "SteadySolver", "solve"]
