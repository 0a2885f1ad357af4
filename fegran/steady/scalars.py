"""The border scalars of the steady Newton system: lam with the mass constraint (F60), Delta with (A3) (docs/steady.md)."""
from __future__ import annotations

from typing import Dict

import numpy as np
from mpi4py import MPI

import dolfinx.fem

from fegran.steady.problem import diff_form
from fegran.steady.systems import BorderedSystem, BorderScalar


def multiplier_scalar(problem) -> BorderScalar:
    """The scalar ``lam`` of (F40) with its equation, the mass constraint (F60)."""
    comm = problem.comm
    dG: Dict[int, object] = {}        # compiled dG/dmu per scalar variable

    def residual() -> float:
        return comm.allreduce(dolfinx.fem.assemble_scalar(problem.constraint_form), op=MPI.SUM)

    def corner(system: BorderedSystem) -> np.ndarray:
        """``dG/dmu_k``: 0 for lam and Delta (y = Delta eta cancels in F60), -1 for f."""
        out = np.zeros(system.m)
        for k, s in enumerate(system.scalars):
            if s.var is None:
                continue
            if id(s.var) not in dG:
                d = diff_form(problem.constraint_ufl, s.var)
                dG[id(s.var)] = None if d is None else dolfinx.fem.form(d)
            if dG[id(s.var)] is not None:
                out[k] = comm.allreduce(dolfinx.fem.assemble_scalar(dG[id(s.var)]), op=MPI.SUM)
        return out

    return BorderScalar(
        name="lam",
        get=lambda: problem.lam,
        set=lambda v: setattr(problem, "lam", v),
        column=lambda system: system.owned_vector(problem.J_zlam_form),
        row=lambda system: system.owned_vector(problem.J_lamz_form),
        corner=corner,
        residual=residual,
        var=problem.var["lam"],
    )


def amplitude_scalar(problem, Yc_target: float) -> BorderScalar:
    """Delta as an extra unknown, fixed by the amplitude equation ``Yc(z) = Yc_target`` (cmass).

    Near a pitchfork, Delta is a bad parameter (the branch is vertical in
    ``Yc``) while ``Yc`` is a good one; solving for Delta at fixed ``Yc``
    lands on the broken branch where "strip + small mode at fixed Delta"
    falls back to the strip.  With ``y`` scaled by Delta, ``Yc`` does not
    depend on Delta explicitly, so the corner entries are zero.
    """
    comm = problem.comm
    target = float(Yc_target)

    def row(system: BorderedSystem) -> np.ndarray:
        num = comm.allreduce(dolfinx.fem.assemble_scalar(problem._func_forms["Yc_num"]), op=MPI.SUM)
        den = comm.allreduce(dolfinx.fem.assemble_scalar(problem._func_forms["Yc_den"]), op=MPI.SUM)
        dnum = system.owned_vector(problem.lazy_form("dYc_num"))
        dden = system.owned_vector(problem.lazy_form("dYc_den"))
        return (dnum - (num / den) * dden) / den

    def set_delta(v: float) -> None:
        problem.parameters["delta"].value = v      # no positivity check inside Newton

    return BorderScalar(
        name="delta",
        get=lambda: problem.delta,
        set=set_delta,
        column=lambda system: system.owned_vector(problem.lazy_form("dR_ddelta")),
        row=row,
        corner=lambda system: np.zeros(system.m),     # Yc depends on neither lam nor Delta
        residual=lambda: problem.Yc() - target,
        var=problem.var["delta"],
    )


__all__ = ["multiplier_scalar", "amplitude_scalar"]
