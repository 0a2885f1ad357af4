r"""Fourier-Galerkin truncation of the full nonlinear 2D steady problem (F20)-(F60).

An independent check of the weakly nonlinear theory (:mod:`fegran.wnl.coefficients`) that
does not use its derivation.  In the box ``[0,1] x [0,Delta]`` with
``k = pi/Delta`` the reflection-symmetric steady states are expanded as

.. math::  \psi(x,y) = \sum_{n=0}^{N} \phi_n(x) \cos(n k y)            \qquad (FG1)

which satisfies ``psi_y = 0`` at ``y = 0, Delta`` (F30) term by term.  With
``theta = k y in [0, pi]`` and the cosine projection
``[g]_n(x) = (eps_n/pi) int_0^pi g(x,theta) cos(n theta) dtheta``
(``eps_0 = 1``, ``eps_n = 2``) the problem becomes, for n = 0..N,

.. math::
   \phi_n'' - n^2 k^2 \phi_n = \mathcal{L}\,[Q(z(\psi))]_n,\qquad
   \phi_n'(0) = 0,\qquad \phi_n'(1) = \mathcal{L}\,\lambda\,[H(z(\psi(1,\cdot)))]_n  \qquad (FG2)

.. math::  \int_0^1 [1/z(\psi)]_0\, dx = f                                     \qquad (FG3)

(FG2) at x = 1 is (F40) with ``lambda`` a global unknown; its definition
``lambda = ∫∫Q/∫H`` follows from integrating the n = 0 equation (docs/model.md),
and (FG3) is the mass constraint (F60) ``(1/Delta)∫∫ dx dy/z = f``, which
fixes ``lambda``.  Discretisation: Chebyshev collocation on the Gauss-Lobatto
points of [0, 1] in x (the boundary rows carry the boundary conditions),
midpoint (DCT-II) quadrature with ``M`` points in theta for the projections,
Clenshaw-Curtis weights for (FG3).  Newton with the exact Jacobian.

The strip state is the ``N = 0`` solution.  The symmetry-breaking branch is
traced *by amplitude*: ``a = phi_1(0)`` is prescribed and ``k^2`` is an extra
unknown, so folds in ``Delta`` (subcritical branches) pose no difficulty.  The
centre of mass (cmass) of the paper, with ``y`` measured from the box middle
and normalised by ``Delta``, follows from the odd cosine modes of ``1/z``:

.. math::  Y_c = -\frac{2}{\pi^2 f}\sum_{n\ \mathrm{odd}} \frac{1}{n^2}\int_0^1 [1/z]_n\,dx  \qquad (FG4)

since ``(1/pi) int_0^pi (theta/pi - 1/2) cos(n theta) dtheta = -2/(pi^2 n^2)``
for odd n and 0 for even n >= 0.

The nonlinearity is ``z(psi)``, ``psi = ∫_1^z F``.  Instead of inverting psi
from scratch at every iterate, the grid values of ``z`` are carried along and
advanced with every Newton increment ``dpsi`` by solving
``∫_{z_old}^{z_new} F(s) ds = dpsi`` (Gauss-Legendre in ``log(z-1)``), which is
exact to round-off; :meth:`FourierGalerkin.psi_consistency` checks it against
:meth:`fegran.constitutive.relations.CRSet.psi`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Optional, Sequence, Tuple

import numpy as np

from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ConvergenceError, ParameterError, require_positive

# ---------------------------------------------------------------------------
# Chebyshev collocation on [0, 1]
# ---------------------------------------------------------------------------


N_X_DEFAULT = 96          #: Chebyshev intervals of the 1D collocation (sigma_min, WNL route b); C to ~1e-9 at L = 1.25e4


def cheb01(n: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Lobatto points ``x_j = (1 - cos(pi j/n))/2`` (x_0 = 0, x_n = 1).

    Returns ``(x, D1, D2, w)``: first- and second-derivative matrices
    (Trefethen's ``cheb`` with the negative-sum trick, mapped to [0, 1]) and
    the Clenshaw-Curtis weights of ``∫_0^1``; read-only arrays, made once per ``n``.
    """
    n = int(n)
    if n < 4:
        raise ParameterError("n_x", n, ">= 4")
    return _cheb01(n)


@lru_cache(maxsize=8)
def _cheb01(n: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    j = np.arange(n + 1)
    t = np.cos(np.pi * j / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** j
    T = np.tile(t, (n + 1, 1)).T
    dT = T - T.T
    D = np.outer(c, 1.0 / c) / (dT + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    D1 = -2.0 * D                     # x = (1 - t)/2, d/dx = -2 d/dt
    D2 = D1 @ D1
    # Clenshaw-Curtis weights on [-1, 1] (Trefethen, clencurt), halved for [0, 1]
    theta = np.pi * j / n
    w = np.zeros(n + 1)
    v = np.ones(n - 1)
    ii = np.arange(1, n)
    if n % 2 == 0:
        w[0] = w[n] = 1.0 / (n * n - 1)
        for k in range(1, n // 2):
            v -= 2.0 * np.cos(2 * k * theta[ii]) / (4 * k * k - 1)
        v -= np.cos(n * theta[ii]) / (n * n - 1)
    else:
        w[0] = w[n] = 1.0 / (n * n)
        for k in range(1, (n - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * theta[ii]) / (4 * k * k - 1)
    w[ii] = 2.0 * v / n
    out = ((1.0 - t) / 2.0, D1, D2, 0.5 * w)
    for a in out:
        a.setflags(write=False)
    return out


_GL16 = np.polynomial.legendre.leggauss(16)


def _int_F(crs: CRSet, za: np.ndarray, zb: np.ndarray) -> np.ndarray:
    """``∫_za^zb F(s) ds`` elementwise: Gauss-Legendre panels in ``u = log(z - 1)``."""
    ua, ub = np.log(za - 1.0), np.log(zb - 1.0)
    npan = int(max(1, np.ceil(np.max(np.abs(ub - ua)) / 0.5)))
    xg, wg = _GL16
    total = np.zeros_like(ua)
    for p in range(npan):
        a_ = ua + (ub - ua) * p / npan
        b_ = ua + (ub - ua) * (p + 1) / npan
        h, m = 0.5 * (b_ - a_), 0.5 * (b_ + a_)
        u = m[..., None] + h[..., None] * xg
        s = np.exp(u)
        total += h * np.sum(crs.F(1.0 + s) * s * wg, axis=-1)
    return total


def advance_z(crs: CRSet, z: np.ndarray, dpsi: np.ndarray, tol: float = 1e-15) -> np.ndarray:
    """``z_new`` with ``psi(z_new) = psi(z) + dpsi`` (Newton on ``∫_z^{z_new} F = dpsi``).

    Raises :class:`~fegran.base.errors.ConvergenceError` if the iterate would reach close packing
    ``z <= 1`` (the CRs' bound; the solver says when it binds).
    """
    z = np.asarray(z, dtype=float)
    dpsi = np.asarray(dpsi, dtype=float)
    zn = z + dpsi / crs.F(z)
    zn = np.where(zn > 1.0, zn, 1.0 + 0.5 * (z - 1.0))
    prev = np.inf
    for _ in range(60):
        r = _int_F(crs, z, zn) - dpsi
        step = r / crs.F(zn)
        zt = zn - step
        zt = np.where(zt > 1.0, zt, 1.0 + 0.5 * (zn - 1.0))
        if np.any(zt - 1.0 < 1e-10):
            raise ConvergenceError("the Fourier-Galerkin iterate reaches close packing (z -> 1): "
                                   "the amplitude is beyond the range of this branch")
        rel = float(np.max(np.abs(zt - zn) / zn))
        zn = zt
        # converged, or stagnating at the round-off level of the quadrature
        if rel < tol or (rel < 1e3 * tol and rel > 0.5 * prev):
            return zn
        prev = rel
    if np.any(zn <= 1.0 + 1e-12):
        raise ConvergenceError("z reached close packing (z <= 1) in the Fourier-Galerkin solver")
    raise ConvergenceError("advance_z: inversion of psi(z) did not converge")


# ---------------------------------------------------------------------------
# The Fourier-Galerkin system
# ---------------------------------------------------------------------------


@dataclass
class FGSolution:
    """One steady state of the truncated problem (FG1)-(FG3)."""

    kappa: float              #: k^2 (k = pi/Delta)
    lam: float                #: the multiplier lambda of (F40)
    Phi: np.ndarray = field(repr=False)   #: (n_x+1, N+1) mode profiles phi_n(x_i)
    z: np.ndarray = field(repr=False)     #: (n_x+1, M) z on the collocation x theta grid
    amplitude: float = 0.0    #: a = phi_1(0) (cosine amplitude; the paper's A is a/2 at leading order)
    yc: float = 0.0           #: centre of mass Y_c (cmass), (FG4)
    newton_iterations: int = 0
    residual: float = 0.0

    @property
    def k(self) -> float:
        return math.sqrt(self.kappa)

    @property
    def delta(self) -> float:
        return math.pi / math.sqrt(self.kappa) if self.kappa > 0 else math.inf


class FourierGalerkin:
    """Truncated cosine-Galerkin form (FG1)-(FG3) of the 2D steady problem at fixed (L, f).

    Parameters: ``n_modes`` = N (modes 0..N), ``n_x`` Chebyshev intervals,
    ``n_theta`` midpoint points in ``theta = k y`` (default ``4(N+1)``, >= 8).
    """

    def __init__(self, L: float, f: float, crs: Optional[CRSet] = None, n_modes: int = 6,
                 n_x: int = 64, n_theta: Optional[int] = None):
        self.crs = crs or get_crs()
        self.L = require_positive("L", L)
        self.f = float(f)
        if int(n_modes) < 0:
            raise ParameterError("n_modes", n_modes, ">= 0")
        self.N = int(n_modes)
        self.x, self.D1, self.D2, self.w = cheb01(n_x)
        self.nx1 = self.x.size
        M = int(n_theta) if n_theta is not None else max(8, 4 * (self.N + 1))
        if M <= self.N:
            raise ParameterError("n_theta", M, f"> n_modes = {self.N}")
        self.M = M
        self.theta = (np.arange(M) + 0.5) * np.pi / M
        n = np.arange(self.N + 1)
        self.Cm = np.cos(np.outer(self.theta, n))                       # (M, N+1) synthesis
        eps = np.where(n == 0, 1.0, 2.0)
        self.P = (eps[:, None] / M) * self.Cm.T                          # (N+1, M) projection
        self.n2 = (n * n).astype(float)
        self._strip: Optional[FGSolution] = None

    # -- pieces -------------------------------------------------------------
    def _fields(self, z: np.ndarray) -> dict:
        d = self.crs.derivatives(z, 1)
        F = d["F"]
        return {"F": F, "Q": d["Q"], "H": d["H"], "Q_psi": d["Q_z1"] / F, "H_psi": d["H_z1"] / F,
                "g": 1.0 / z, "g_psi": -1.0 / (z * z * F)}

    def _yc(self, z: np.ndarray) -> float:
        gn = (1.0 / z) @ self.P.T                                        # [1/z]_n(x_i)
        s = 0.0
        for n in range(1, self.N + 1, 2):
            s += float(self.w @ gn[:, n]) / n**2
        # odd modes of 1/z beyond N (aliasing-free up to M-1) also carry centre of mass
        P_hi = (2.0 / self.M) * np.cos(np.outer(np.arange(self.N + 1, self.M), self.theta))
        gh = (1.0 / z) @ P_hi.T
        for i, n in enumerate(range(self.N + 1, self.M)):
            if n % 2 == 1:
                s += float(self.w @ gh[:, i]) / n**2
        return -2.0 / (math.pi**2 * self.f) * s

    def _assemble(self, Phi, lam, kappa, z, amplitude: Optional[float]):
        N1, nx1, L = self.N + 1, self.nx1, self.L
        fl = self._fields(z)
        R = self.D2 @ Phi - kappa * Phi * self.n2[None, :] - L * (fl["Q"] @ self.P.T)
        Hn = fl["H"][-1, :] @ self.P.T
        R[0, :] = (self.D1 @ Phi)[0, :]
        R[-1, :] = (self.D1 @ Phi)[-1, :] - L * lam * Hn
        r_mass = float(self.w @ (fl["g"] @ self.P[0])) - self.f
        n_unk = N1 * nx1 + 1 + (amplitude is not None)
        J = np.zeros((n_unk, n_unk))
        Jq = np.einsum("nj,ij,jm->inm", self.P, fl["Q_psi"], self.Cm)   # d[Q]_n/dphi_m at x_i
        Jh = self.P @ (fl["H_psi"][-1, :, None] * self.Cm)              # d[H]_n/dphi_m at x = 1
        Jg = (fl["g_psi"] * self.P[0][None, :]) @ self.Cm               # (nx1, N+1) d[1/z]_0/dphi_m
        eye = np.eye(nx1)
        for nn in range(N1):
            rs = slice(nn * nx1, (nn + 1) * nx1)
            for m in range(N1):
                cs = slice(m * nx1, (m + 1) * nx1)
                blk = -L * np.diag(Jq[:, nn, m])
                if nn == m:
                    blk = blk + self.D2 - kappa * self.n2[nn] * eye
                blk[0, :] = self.D1[0, :] if nn == m else 0.0
                blk[-1, :] = self.D1[-1, :] if nn == m else 0.0
                blk[-1, -1] -= L * lam * Jh[nn, m]
                J[rs, cs] = blk
            J[nn * nx1 + nx1 - 1, N1 * nx1] = -L * Hn[nn]
            if amplitude is not None:
                col = N1 * nx1 + 1
                J[rs, col] = -self.n2[nn] * Phi[:, nn]
                J[nn * nx1, col] = 0.0
                J[nn * nx1 + nx1 - 1, col] = 0.0
        for m in range(N1):
            J[N1 * nx1, m * nx1:(m + 1) * nx1] = self.w * Jg[:, m]
        res = [R.T.ravel(), [r_mass]]
        if amplitude is not None:
            J[-1, 1 * nx1 + 0] = 1.0
            res.append([Phi[0, 1] - amplitude])
        return np.concatenate(res), J

    def _newton(self, Phi, lam, kappa, z, amplitude, max_it: int = 40, tol: float = 1e-13):
        N1, nx1 = self.N + 1, self.nx1
        hist: list = []
        steps: list = []
        for it in range(max_it):
            r, J = self._assemble(Phi, lam, kappa, z, amplitude)
            hist.append(float(np.max(np.abs(r))))
            d = -np.linalg.solve(J, r)
            dPhi = d[:N1 * nx1].reshape(N1, nx1).T
            Phi = Phi + dPhi
            lam = lam + d[N1 * nx1]
            if amplitude is not None:
                kappa = kappa + d[N1 * nx1 + 1]
            z = advance_z(self.crs, z, dPhi @ self.Cm.T)
            scale = max(1.0, float(np.max(np.abs(Phi))))
            step = float(np.max(np.abs(dPhi))) / scale
            steps.append(step)
            # converged: step at the tolerance, or stagnating at the round-off floor of the collocation
            if step < tol or (it >= 2 and step < 1e3 * tol and step > 0.25 * steps[-2]):
                r, _ = self._assemble(Phi, lam, kappa, z, amplitude)
                return Phi, lam, kappa, z, it + 1, float(np.max(np.abs(r)))
        raise ConvergenceError(f"Fourier-Galerkin Newton did not converge in {max_it} iterations", hist)

    # -- public -------------------------------------------------------------
    def solve_strip(self, z_guess: Optional[np.ndarray] = None, lam_guess: Optional[float] = None) -> FGSolution:
        """The strip state (all n >= 1 modes zero): Chebyshev collocation of (F20)-(F60) in 1D.

        The initial guess is the shooting solution (:func:`fegran.strip.shooting.shoot`)
        unless ``z_guess`` (values at the nodes) and ``lam_guess`` (default 1) are
        given; the converged answer depends only on the collocation equations.
        """
        if self._strip is not None and z_guess is None:
            return self._strip
        if z_guess is None:
            from fegran.strip.shooting import shoot
            st = shoot(self.L, self.f, self.crs)
            z_guess, lam = st.Z_at(self.x), st.lam
        else:
            lam = 1.0 if lam_guess is None else float(lam_guess)
        zx = np.asarray(z_guess, dtype=float)
        Phi = np.zeros((self.nx1, self.N + 1))
        Phi[:, 0] = self.crs.psi(zx)
        z = np.repeat(zx[:, None], self.M, axis=1)
        # solve the n = 0 block alone (a 1-mode, 1-point copy of the same system; itself if it is one)
        sub = self if (self.N, self.M) == (0, 1) else FourierGalerkin(self.L, self.f, self.crs, n_modes=0,
                                                                       n_x=self.nx1 - 1, n_theta=1)
        P0, lam, _, z0, its, res = sub._newton(Phi[:, :1].copy(), lam, 0.0, z[:, :1].copy(), None)
        Phi[:, 0] = P0[:, 0]
        z = np.repeat(z0, self.M, axis=1)
        sol = FGSolution(kappa=0.0, lam=lam, Phi=Phi, z=z, amplitude=0.0, yc=0.0,
                         newton_iterations=its, residual=res)
        self._strip = sol
        return sol

    def linear_mode(self, n: int = 1, vector: bool = True) -> Tuple[float, Optional[np.ndarray]]:
        """Lowest eigenpair of the linearisation about the strip for cosine mode n.

        ``-phi'' + L Q_Psi phi = sigma phi`` with ``phi'(0) = 0`` and
        ``phi'(1) = L lam H_Psi(Z(1)) phi(1)`` (F130-F150), from the same
        collocation (boundary values eliminated).  Returns ``(sigma_min, Y)``
        with ``Y(0) = 1`` (``Y = None`` with ``vector=False``); ``k_c^2 = -sigma_min``.
        """
        s = self.solve_strip()
        z = s.z[:, 0]
        fl = self._fields(z)
        beta = self.L * s.lam * fl["H_psi"][-1]
        return chebyshev_eigen(self.D1, self.D2, self.L * fl["Q_psi"], beta, vector=vector)

    def solve_amplitude(self, a: float, guess: Optional[FGSolution] = None) -> FGSolution:
        """Steady state with ``phi_1(0) = a`` prescribed and ``k^2`` unknown (branch by amplitude)."""
        if self.N < 1:
            raise ParameterError("n_modes", self.N, ">= 1 for a symmetry-breaking state")
        strip = self.solve_strip()
        if guess is None:
            sigma, Y = self.linear_mode()
            Phi = strip.Phi.copy()
            Phi[:, 1] = a * Y
            kappa, lam, z_ref, Phi_ref = -sigma, strip.lam, strip.z, strip.Phi
        else:
            r = a / guess.amplitude if guess.amplitude != 0 else 1.0
            Phi = guess.Phi.copy()
            for nn in range(1, self.N + 1):       # leading-order scaling phi_n ~ a^n
                Phi[:, nn] *= r**nn
            kappa, lam, z_ref, Phi_ref = guess.kappa, guess.lam, guess.z, guess.Phi
        z = advance_z(self.crs, z_ref, (Phi - Phi_ref) @ self.Cm.T)
        Phi, lam, kappa, z, its, res = self._newton(Phi, lam, kappa, z, float(a))
        return FGSolution(kappa=kappa, lam=lam, Phi=Phi, z=z, amplitude=float(a), yc=self._yc(z),
                          newton_iterations=its, residual=res)

    def branch(self, amplitudes: Sequence[float]) -> list:
        """Solutions along increasing amplitudes, each started from the previous one."""
        out, prev = [], None
        for a in amplitudes:
            prev = self.solve_amplitude(a, prev)
            out.append(prev)
        return out

    def psi_consistency(self, sol: FGSolution) -> float:
        """``max |psi(z_grid) - synthesis(Phi)| / max |psi|``: the carried z against a fresh psi(z)."""
        psi_g = sol.Phi @ self.Cm.T
        return float(np.max(np.abs(self.crs.psi(sol.z) - psi_g)) / np.max(np.abs(psi_g)))


def chebyshev_eigen(D1: np.ndarray, D2: np.ndarray, V: np.ndarray, beta: float,
                    vector: bool = True) -> Tuple[float, Optional[np.ndarray]]:
    """Lowest eigenpair of ``-u'' + V u = sigma u``, ``u'(0) = 0``, ``u'(1) = beta u(1)``.

    Collocation with the two boundary values eliminated through the boundary
    rows; returns ``(sigma_min, u)`` with ``u(0) = 1``, or ``(sigma_min, None)``
    with ``vector=False`` (eigenvalues only, cheaper).
    """
    n = D1.shape[0] - 1
    I = np.arange(1, n)
    Bb = np.array([[D1[0, 0], D1[0, n]], [D1[n, 0], D1[n, n] - beta]])
    Bi = np.vstack([D1[0, I], D1[n, I]])
    E = -np.linalg.solve(Bb, Bi)                     # [u_0, u_n] = E u_I
    A = -D2 + np.diag(V)
    AI = A[np.ix_(I, I)] + A[np.ix_(I, [0, n])] @ E
    ev, vec = np.linalg.eig(AI) if vector else (np.linalg.eigvals(AI), None)      # eigvals: 0.6x the cost
    real = np.abs(ev.imag) < 1e-8 * np.maximum(1.0, np.abs(ev.real))
    if not np.any(real):
        raise ConvergenceError("chebyshev_eigen: no real eigenvalue")
    idx = np.where(real)[0][np.argmin(ev.real[real])]
    if not vector:
        return float(ev.real[idx]), None
    uI = vec[:, idx].real
    ub = E @ uI
    u = np.concatenate([[ub[0]], uI, [ub[1]]])
    return float(ev.real[idx]), u / u[0]


def fit_bifurcation(branch: Sequence[FGSolution], degree: int = 3) -> dict:
    """Fit ``k^2 = k_c^2 - C_a a^2 + c_2 a^4 + ...`` along a branch parametrised by ``a = phi_1(0)``.

    Returns ``kc2`` (intercept), ``C_cos`` (per cosine amplitude a) and ``C``
    in the paper's convention ``k_c^2 - k^2 = C |A|^2`` with
    ``psi = Psi + A Y e^{iky} + c.c.``, i.e. ``a = 2A`` and ``C = 4 C_cos``.
    ``degree`` is the polynomial degree in ``a^2``.
    """
    a2 = np.array([s.amplitude**2 for s in branch])
    k2 = np.array([s.kappa for s in branch])
    if a2.size < degree + 1:
        raise ParameterError("branch", a2.size, f"at least degree+1 = {degree + 1} points")
    c = np.polynomial.polynomial.polyfit(a2, k2, degree)
    return {"kc2": float(c[0]), "C_cos": float(-c[1]), "C": float(-4.0 * c[1]),
            "coefficients": c.tolist()}
