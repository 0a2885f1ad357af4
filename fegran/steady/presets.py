"""Option sets of the steady Newton solve: the linear-solver presets and the SNES defaults (docs/steady.md)."""
from __future__ import annotations

from typing import Dict, Optional


def _krylov(amg: Dict[str, Optional[str]]) -> Dict[str, Optional[str]]:
    """GMRES on the bordered matrix, preconditioned by :class:`~fegran.steady.bordered_amg.BorderedAMG` with ``amg``."""
    opts: Dict[str, Optional[str]] = {
        "ksp_type": "gmres", "ksp_rtol": "1e-10", "ksp_atol": "1e-14", "ksp_max_it": "500",
        "ksp_gmres_restart": "100", "pc_type": "python",      # python: BorderedAMG (SteadySolver attaches it)
    }
    opts.update({"border_" + k: v for k, v in amg.items()})
    return opts


#: Option sets for the bordered system.  Keys without prefix; values ``None`` are flags.
PRESETS: Dict[str, Dict[str, Optional[str]]] = {
    # Direct solve of the full bordered matrix (robust; the default).  MUMPS ordering QAMD
    # (ICNTL(7) = 6) detects the dense mass row (F60); the default ordering does not, and
    # its analysis phase then costs ~100x the numerical factorisation (measured: 0.96 s vs
    # 0.007 s at 16k dofs).
    "lu": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
           "mat_mumps_icntl_7": "6"},
    "gmres-hypre": _krylov({"pc_type": "hypre", "pc_hypre_type": "boomeramg"}),
    "gmres-gamg": _krylov({"pc_type": "gamg"}),
}

#: SNES defaults.  rtol is tight because the mass constraint (F60) must hold to ~1e-10
#: while the z residual is O(L); Newton converges quadratically, so this costs ~1 step.
SNES_DEFAULTS: Dict[str, Optional[str]] = {
    "snes_type": "vinewtonrsls",
    "snes_linesearch_type": "bt",
    "snes_rtol": "1e-11",
    "snes_atol": "1e-10",
    "snes_stol": "1e-14",
    "snes_max_it": "50",
}


__all__ = ["PRESETS", "SNES_DEFAULTS"]
