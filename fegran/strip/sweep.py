r"""Strip states at one ``L`` for many ``f``: continuation in ``f`` (``docs/phase.md``).

A sweep over ``f`` at fixed ``L`` (the instability interval, the ``B`` samples,
the ``Delta_c`` roots of the phase diagram) needs the strip state of (F20)-(F60)
at a few hundred nearby area fractions.  From scratch, every one is a shooting
root search over ~16 ODE integrations.  A :class:`StripSweep` keeps what was
solved at its ``L`` and starts every new solve from it:

* :meth:`StripSweep.shoot`: the shooting state, the root search started from
  the masses integrated before at this ``L`` (:class:`~fegran.strip.shooting.MassTable`;
  ~3 integrations instead of ~16);
* :meth:`StripSweep.collocation`: the Chebyshev collocation strip
  (:meth:`~fegran.strip.fourier.FourierGalerkin.solve_strip`), Newton started
  from the converged strip at the nearest ``f`` already solved (from the
  shooting state if that Newton fails);
* :meth:`StripSweep.sigma`: ``sigma_min`` by each method, remembered per ``f``
  (Brent's method re-evaluates its bracket ends, which are scan samples).

Each state is the same solution of the same discrete equations as from scratch
(the same root, Newton to the same tolerance): only the start is nearer, so the
numbers agree with the from-scratch ones to the solvers' tolerances
(``tests/test_phase.py`` compares the two routes).
"""
from __future__ import annotations

import math
from typing import Callable, Dict, Tuple

import numpy as np

from fegran.base.errors import ConvergenceError, require_positive
from fegran.constitutive.relations import CRSet
from fegran.strip.fourier import N_X_DEFAULT, FourierGalerkin
from fegran.strip.shooting import MassTable, StripState, check_f, shoot


class StripSweep:
    """The strip states of one ``L`` (the CR set's own coefficient) and one CR set, each solve continued from the others."""

    def __init__(self, L: float, crs: CRSet):
        self.L = require_positive("L", L)
        self.crs = crs
        self.masses = MassTable(self.L, crs)
        self._solved: Dict[int, Dict[float, FourierGalerkin]] = {}          #: n_x -> {f: collocation, strip solved}
        self._sigma: Dict[tuple, Tuple[float, float]] = {}
        self.newton_restarts = 0              #: collocation solves that fell back to the shooting start
        self.newton_iterations = 0            #: collocation Newton iterations, all solves

    def check(self, L: float, crs: CRSet) -> None:
        """A sweep serves its own ``L`` and CR set only."""
        if float(L) != self.L or crs != self.crs:
            raise ValueError(f"this sweep is for L = {self.L:g} ({self.crs.name}), not L = {float(L):g} ({crs.name})")

    def shoot(self, f: float) -> StripState:
        """:func:`~fegran.strip.shooting.shoot` at ``f``, its root search started from this sweep's masses."""
        return shoot(self.L, f, self.crs, table=self.masses)

    def collocation(self, f: float, n_x: int = N_X_DEFAULT) -> FourierGalerkin:
        """The one-mode collocation (``n_modes=0, n_theta=1``) at ``f`` with its strip solved.

        Newton starts from the converged strip at the nearest ``f`` solved
        before with the same ``n_x``; if it fails (e.g. close to ``f_max`` at
        large ``L``), from the shooting state, as from scratch.
        """
        f = check_f(self.L, f, self.crs)
        n_x = int(n_x)
        done = self._solved.setdefault(n_x, {})
        if f in done:                            # Brent's method comes back to its bracket ends
            return done[f]
        fg = FourierGalerkin(self.L, f, self.crs, n_modes=0, n_x=n_x, n_theta=1)
        strip = None
        if done:
            z, lam = self._guess(done, f)
            try:
                strip = fg.solve_strip(z, lam_guess=lam)
            except ConvergenceError:
                self.newton_restarts += 1
        if strip is None:
            st = self.shoot(f)
            strip = fg.solve_strip(st.Z_at(fg.x), lam_guess=st.lam)
        done[f] = fg
        self.newton_iterations += strip.newton_iterations
        return fg

    @staticmethod
    def _guess(done: Dict[float, FourierGalerkin], f: float) -> Tuple[np.ndarray, float]:
        """``(z, lam)`` at ``f`` from the two strips solved nearest to it (in ``log f``): ``log(z - 1)``
        and ``log lam`` linear in ``log f`` (``Z ~ 1/f`` where the strip is dilute), or the nearest alone."""
        lf = math.log(f)
        near = [(fi, fg.solve_strip()) for fi, fg in sorted(done.items(), key=lambda t: abs(math.log(t[0]) - lf))]
        fa, za, la = near[0][0], near[0][1].z[:, 0], near[0][1].lam
        if len(near) == 1:
            return za, la
        fb, zb, lb = near[1][0], near[1][1].z[:, 0], near[1][1].lam
        c = (lf - math.log(fa)) / (math.log(fb) - math.log(fa))
        z = 1.0 + np.exp((1.0 - c) * np.log(za - 1.0) + c * np.log(zb - 1.0))
        return z, math.exp((1.0 - c) * math.log(la) + c * math.log(lb))

    def sigma(self, f: float, method: str, opts: dict, compute: Callable[[], Tuple[float, float]]) -> Tuple[float, float]:
        """``(sigma_min, noise)`` at ``f`` by ``method`` with ``opts``: ``compute()`` once, then remembered."""
        key = (method, float(f), tuple(sorted(opts.items())))
        if key not in self._sigma:
            self._sigma[key] = compute()
        return self._sigma[key]


__all__ = ["StripSweep"]
