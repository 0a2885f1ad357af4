r"""Dispersion relation of the strip: growth rates ``sigma(k)`` of lateral modes ``cos(k y)``.

The time-dependent friction model of :mod:`fegran.evolve` (the same weak form,
:class:`fegran.evolve.forms.FrictionForms`, the same unknowns ``(nt, pi, q)``,
the same CR set and the same vertex-rule lumping) is linearised about its
y-independent steady state, the strip, on the 1D graded mesh of the run's
x-direction.  A perturbation ``du(x) cos(k y) e^{sigma t}`` of every field, tested
with ``chi(x) cos(k y)``, gives after the y-average

.. math::  \sigma\,B\,du = -A\,du,\qquad
    B = \partial_u \int_h S(u)\cdot\chi,\quad
    A = \partial_u \Big[G(u;\chi) + \int_h A_q(u)\,r\Big],

a non-symmetric generalised eigenproblem with singular ``B`` (the jamming
row ``q - p_j(nt)`` is algebraic).  The y-average is done by the gradient the
forms are given: ``[c_0', 0]`` for the base state, ``[dc', k\,dc]`` for
perturbations and tests, so ``cos^2`` and ``sin^2`` terms both average to 1/2
(a common factor) and the mixed ones vanish.  ``ufl.derivative`` does the
linearisation, so no equation is written twice.

Base state.  The *discrete* strip of these forms on the same 1D mesh (the
pseudo-transient Newton of ``Dispersion._steady``: backward-Euler steps with
``dt`` growing to 1e12, which keep the mass ``∫ nt = f`` exactly), not the
interpolant of the shooting strip.  At ``sigma = 0`` and ``k > 0`` the density row
``D ∫ grad_k(dP).grad_k(phi) = 0`` forces ``dP = d(p + q) = 0``, and the energy row
becomes the linearised steady problem at fixed pressure: so the zero crossing
``k_c`` is that of the steady linearised operator (the paper's (F130)-(F150))
on this mesh, for every ``D``, and converges to the shooting ``k_c`` as h^2.

``k = 0``.  The mass ``∫ nt`` is conserved, and the strips form a family in
``f``: ``sigma = 0`` with the eigenvector ``d(strip)/df`` (nonzero mass).  Every
other mode of ``k = 0`` has zero mass (``sigma ∫ dnt = 0``).  At fixed mass this
mode is not admissible, so :meth:`Dispersion.sigma` drops at ``k = 0`` the one
eigenpair whose density carries mass (the lumped ``∫ dnt`` relative to the
vector's size above 1e-6).  For small ``k > 0`` it is the branch that becomes
the lateral instability, ``sigma ~ k^2``.

Eigen solver: SLEPc Krylov-Schur, shift-and-invert at a target ``tau`` with
``EPS_TARGET_REAL``; ``tau`` starts above zero and is moved just above the largest
real part found until the leading eigenvalue no longer changes, so the
eigenvalues nearest ``tau`` in real part are those of largest real part
(checked against a dense QZ of the same pencil in ``tests/test_dispersion.py``).

Another time-dependent model (e.g. an inertial one) plugs in through
``model=``: a factory ``model(mesh, crs, L, D, strip, **options)`` returning
an object with ``n_fields``, ``storage``, ``operators``, ``algebraic`` and
``strip_guess`` (see :func:`friction_model`); field 0 must be the density.
The inertial model (``model="inertial", tau=eps``, :func:`inertial_model`) is one:
:func:`tau_scan` tabulates its ``k_c, k_max, sigma_max`` and admissible modes against
``tau`` beside the friction model, and :func:`sigma_reduced_mobility` computes its real
rates independently, as the fixed point ``sigma = sigma_friction(k; D/(1 + eps sigma))``
of the friction pencil (docs/dispersion.md §8).
"""
from __future__ import annotations

import logging
import math
from typing import Callable, List, Optional, Union

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from scipy.optimize import brentq, minimize_scalar
from slepc4py import SLEPc

import dolfinx.fem
import dolfinx.fem.petsc

from fegran.base import dolfinx_compat as compat
from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.base.mesh import driving_wall_tags, graded_interval
from fegran.constitutive.relations import CRSet, get_crs
from fegran.strip.shooting import StripState, check_f, shoot
from fegran.evolve.config import MODELS
from fegran.evolve.forms import FrictionForms, InertialForms

log = logging.getLogger("fegran.evolve")
_LU = "mumps" if PETSc.Sys.hasExternalPackage("mumps") else "superlu"


def friction_model(mesh, crs: CRSet, L: float, D: float, strip: StripState, nt_jam: float = 0.995,
                   p_floor: float = 1e-3) -> FrictionForms:
    """The friction model's forms on ``mesh`` with the constants of :class:`fegran.evolve.model.Evolution`."""
    sc = PETSc.ScalarType
    P = 1.0 / (L * strip.lam)
    c = lambda v: dolfinx.fem.Constant(mesh, sc(v))
    return FrictionForms(crs, D=c(D), L=c(L), nt_jam=c(nt_jam), P_jam=c(P), p_floor=c(p_floor * P))


def inertial_model(mesh, crs: CRSet, L: float, D: float, strip: StripState, tau: float = 1000.0,
                   nt_jam: float = 0.995, p_floor: float = 1e-3) -> InertialForms:
    """The inertial model's forms (friction time ``eps = tau``) with the constants of the 2D run."""
    fm = friction_model(mesh, crs, L, D, strip, nt_jam=nt_jam, p_floor=p_floor)
    require_positive("tau", tau)
    return InertialForms(crs, D=fm.D, L=fm.L, nt_jam=fm.nt_jam, P_jam=fm.P_jam, p_floor=fm.p_floor,
                         eps=dolfinx.fem.Constant(mesh, PETSc.ScalarType(tau)))


#: the forms factory of each model name of :data:`fegran.evolve.config.MODELS`
MODEL_FORMS = {"friction": friction_model, "inertial": inertial_model}
assert tuple(MODEL_FORMS) == MODELS


def _g0(c):
    """Gradient of a y-independent base field."""
    return ufl.as_vector([c.dx(0), 0.0])


def _pairs(comps, grad) -> list:
    """``(value, gradient)`` of each component; a vector component (``j``) as ``(value, None)``."""
    return [(c, grad(c)) if len(c.ufl_shape) == 0 else (c, None) for c in comps]


class Dispersion:
    """The time-dependent model (friction by default) linearised about the strip state, lateral modes ``cos(k y)``.

    ``L`` is the CR set's own coefficient (as in :class:`fegran.evolve.config.EvolveConfig`);
    ``cells, beta`` the graded 1D mesh (use the evolve run's ``nx, beta`` to compare with it);
    ``degree`` must be 1 (the vertex-rule lumping of the model is the P1 one).
    ``model_options`` go to ``model`` (friction model: ``nt_jam``, ``p_floor``), except
    ``quad_degree`` (of the flux terms, default 4 as in evolve).
    """

    def __init__(self, L: float, f: float, crs: Optional[CRSet] = None, D: float = 1.0, cells: int = 400,
                 degree: int = 1, beta: float = 3.0, model: Union[str, Callable] = friction_model,
                 tol: float = 1e-12, **model_options):
        crs = get_crs() if crs is None else crs
        require_positive("L", L)
        check_f(L, f, crs)
        require_positive("D", D)
        if not (0.0 <= beta <= 10.0):
            raise ParameterError("beta", beta, "in [0, 10] (x-grading)")
        if not (isinstance(cells, (int, np.integer)) and cells >= 2):
            raise ParameterError("cells", cells, "an integer >= 2")
        if degree != 1:
            raise ParameterError("degree", degree, "1 (the model's vertex-rule lumping is P1)")
        self.L, self.f, self.crs, self.D, self.cells, self.degree, self.beta = L, f, crs, D, int(cells), 1, beta
        self.tol = tol
        qd = int(model_options.pop("quad_degree", 4))
        self.strip = shoot(L, f, crs)
        self.mesh = graded_interval(cells, beta, comm=MPI.COMM_SELF)
        if isinstance(model, str):
            if model not in MODEL_FORMS:
                raise ParameterError("model", model, f"one of {', '.join(MODELS)}")
            model = MODEL_FORMS[model]
        self.model = model(self.mesh, crs, L, D, self.strip, **model_options)
        n = self.model.n_fields
        elements = getattr(self.model, "elements", None)
        self.W = compat.mixed_space(self.mesh, elements() if elements else [("Lagrange", 1, None)] * n)
        self.dx = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": qd})
        self.dxL = compat.vertex_measure(self.mesh)
        self.ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=driving_wall_tags(self.mesh),
                              metadata={"quadrature_degree": qd})
        self.map_n = np.asarray(self.W.sub(0).collapse()[1], dtype=np.int32)
        self.u0 = dolfinx.fem.Function(self.W)
        self.k = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        self._steady()
        self._build_pencil()
        self._cache = {}

    # -- the strip of the discrete model -------------------------------------------
    def _steady(self) -> None:
        """Discrete strip: backward-Euler steps of the 1D (k = 0) model with dt -> 1e12 (mass exact)."""
        fm, W = self.model, self.W
        for i in range(fm.n_fields):
            Vi, mi = W.sub(i).collapse()
            gi = dolfinx.fem.Function(Vi)
            gi.interpolate(lambda x, i=i: fm.strip_guess(self.strip, x)[i])
            self.u0.x.array[np.asarray(mi)] = gi.x.array
        # scale the density to the discrete mass f (as Evolution.set_initial_state does)
        mass = dolfinx.fem.form(ufl.split(self.u0)[0] * self.dxL)
        self.u0.x.array[self.map_n] *= self.f / dolfinx.fem.assemble_scalar(mass)
        u_old = dolfinx.fem.Function(W)
        dt = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(1.0))
        U = _pairs(ufl.split(self.u0), _g0)
        Uo = _pairs(ufl.split(u_old), _g0)
        T = _pairs(ufl.TestFunctions(W), _g0)
        R = (fm.storage(U, T) - fm.storage(Uo, T) + dt * fm.algebraic(U, T)) * self.dxL \
            + dt * fm.operators(U, T, self.dx, self.dxL, self.ds)
        Rf = dolfinx.fem.form(R)
        Jf = dolfinx.fem.form(ufl.derivative(R, self.u0, ufl.TrialFunction(W)))
        Gf = dolfinx.fem.form(fm.operators(U, T, self.dx, self.dxL, self.ds) + fm.algebraic(U, T) * self.dxL)
        b = dolfinx.fem.petsc.create_vector(Rf)
        A = dolfinx.fem.petsc.create_matrix(Jf)
        ksp = PETSc.KSP().create(MPI.COMM_SELF)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType(_LU)
        dx_vec = A.createVecRight()
        x = compat.petsc_vec(self.u0)
        self.steady_history = []
        for dtv in (1e-2, 1e0, 1e2, 1e4, 1e6, 1e9, 1e12):
            dt.value = dtv
            u_old.x.array[:] = self.u0.x.array
            for it in range(30):
                with b.localForm() as bl:
                    bl.set(0.0)
                dolfinx.fem.petsc.assemble_vector(b, Rf)
                A.zeroEntries()
                dolfinx.fem.petsc.assemble_matrix(A, Jf)
                A.assemble()
                ksp.setOperators(A)
                ksp.solve(b, dx_vec)
                step = dx_vec.array
                x.array[:] -= step
                if not np.all(np.isfinite(x.array)):
                    raise ConvergenceError("discrete strip: Newton produced a non-finite iterate",
                                           history=[h["last_step"] for h in self.steady_history])
                rel = float(np.max(np.abs(step)) / max(1.0, np.max(np.abs(x.array))))
                if rel < 1e-13:
                    break
            self.steady_history.append({"dt": dtv, "newton_its": it + 1, "last_step": rel})
        if rel > 1e-10:
            raise ConvergenceError(f"discrete strip: Newton did not converge at dt = {dtv:g} (last relative "
                                   f"step {rel:.2e})", history=[h["last_step"] for h in self.steady_history])
        g = dolfinx.fem.petsc.assemble_vector(Gf)
        self.steady_residual = float(g.norm())
        ksp.destroy()
        nt = self.u0.x.array[self.map_n]
        #: the close-packing safeguard enters the linearisation only where the strip's densest
        #: node passes nt_jam (then q != 0 and dq = p_j'(nt) dnt); a model without one: False
        jam = getattr(self.model, "nt_jam", None)
        self.q_active = bool(jam is not None and np.max(nt) > float(jam.value))
        if self.q_active:
            log.warning("the strip's densest node nt = %.6f is above nt_jam: the jamming field enters "
                        "the linearisation", float(np.max(nt)))

    # -- the pencil -------------------------------------------------------------------
    def _build_pencil(self) -> None:
        fm, W, k = self.model, self.W, self.k
        du = dolfinx.fem.Function(W)              # zero: the linearisation point is u0
        gk = lambda c: ufl.as_vector([c.dx(0), k * c])
        # a vector field (the inertial model's j) stands for (jx(x) cos(k y), -jy(x) sin(k y)), the
        # convention of the gradient [c', k c] of c(x) cos(k y): then j.grad(phi) averages to (jx phi' + k jy phi)/2
        U = [(c0 + c1, _g0(c0) + gk(c1)) if len(c0.ufl_shape) == 0 else (c0 + c1, None)
             for c0, c1 in zip(ufl.split(self.u0), ufl.split(du))]
        T = _pairs(ufl.TestFunctions(W), gk)
        trial = ufl.TrialFunction(W)
        a = fm.operators(U, T, self.dx, self.dxL, self.ds) + fm.algebraic(U, T) * self.dxL
        m = fm.storage(U, T) * self.dxL
        self._a = dolfinx.fem.form(-ufl.derivative(a, du, trial))
        self._m = dolfinx.fem.form(ufl.derivative(m, du, trial))
        self.A = dolfinx.fem.petsc.create_matrix(self._a)
        self.B = dolfinx.fem.petsc.assemble_matrix(self._m)
        self.B.assemble()
        # lumped mass weights of the density dofs: the k = 0 mass-mode test
        wv = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(ufl.TestFunctions(W)[0] * self.dxL))
        self._w_mass = wv.array[self.map_n].copy()

    def matrices(self, k: float):
        """``(A, B)`` of ``A x = sigma B x`` at ``k`` (PETSc; ``A`` is reassembled in place)."""
        self.k.value = float(k)
        self.A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self.A, self._a)
        self.A.assemble()
        return self.A, self.B

    def _eps(self, tau: float, nev: int):
        eps = SLEPc.EPS().create(MPI.COMM_SELF)
        eps.setOperators(self.A, self.B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GNHEP)
        eps.setDimensions(nev, PETSc.DECIDE)
        eps.setTarget(tau)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_REAL)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(tau)
        ksp = st.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType(_LU)          # a pivoting LU: A - tau B has zero diagonal entries
        eps.setTolerances(self.tol, 1000)
        try:
            eps.solve()
        except PETSc.Error as e:     # e.g. LAPACK's reordering of a dense cluster of weakly damped sound modes
            eps.destroy()
            raise ConvergenceError(f"SLEPc failed at target {tau:g} (PETSc error {e.ierr})", history=[tau]) from None
        vr, vi = self.A.createVecRight(), self.A.createVecRight()
        out = []
        for i in range(eps.getConverged()):
            lam = eps.getEigenpair(i, vr, vi)
            out.append((complex(lam), vr.array.copy(), vi.array.copy()))
        eps.destroy()
        return out

    def _mass_share(self, vr: np.ndarray, vi: np.ndarray) -> float:
        n = vr[self.map_n] + 1j * vi[self.map_n]
        return float(abs(np.dot(self._w_mass, n)) / (np.sum(self._w_mass) * np.max(np.abs(n)) + 1e-300))

    def eigenpairs(self, k: float, nev: int = 1):
        """The ``nev`` eigenpairs ``(sigma, vector)`` of largest real part at ``k`` (mass mode dropped at k = 0)."""
        if not (math.isfinite(k) and k >= 0):
            raise ParameterError("k", k, ">= 0 (finite)")
        self.matrices(k)
        want = nev + 2
        # density rates scale with D while D is small and saturate (quasi-static limit) when it is large
        tau = 1e-3 * min(self.D, 1.0) + 1e-9
        # round-off floor of a rate near sigma = 0, relative to the rate scale: the inertial pencil's
        # leading rate near k_c wanders by ~1e-13 between targets (its sound modes make A - tau B
        # less well conditioned), which the relative tests below cannot settle
        floor = 1e-9 * tau
        lead_prev, below_prev = None, False
        leads: List[float] = []
        for sweep in range(12):
            pairs = self._eps(tau, want)
            if k == 0.0:
                pairs = [p for p in pairs if self._mass_share(p[1], p[2]) < 1e-6]
            if len(pairs) < min(nev, 1):
                raise ConvergenceError(f"SLEPc found no eigenpair at k = {k:g} (target {tau:g}; history: "
                                       "leading rates of the earlier targets)", history=leads)
            pairs.sort(key=lambda p: -p[0].real)
            lead = pairs[0][0].real
            leads.append(lead)
            # settled: the target lies above the leading rate and the rate no longer moves (relative
            # to itself, or near sigma = 0 to the scale of the spectrum found).  Two sweeps in a row
            # with the target above it also settle it to 1e-6: the top of the spectrum is found, and
            # what remains is round-off (it grows with D: the density rows scale with D/h^2)
            scale = max(abs(p[0]) for p in pairs)
            below = lead < tau
            if below and lead_prev is not None:
                change = abs(lead - lead_prev)
                # (a complex leading pair -- sound, in the inertial model -- has its real part only to
                # ~tol |sigma - tau|, i.e. relative to |sigma|, not to its real part)
                if change <= 1e-9 * abs(lead) + 1e-11 * scale + floor or \
                        (below_prev and change <= 1e-6 * abs(pairs[0][0])):
                    break
            lead_prev, below_prev = lead, below
            # next target just above the leading rate: shift-invert is accurate to ~tol |sigma - tau|
            gap = lead - pairs[1][0].real if len(pairs) > 1 else abs(lead)
            tau = lead + max(0.5 * abs(lead), 0.1 * gap, 1e-12)
        else:
            raise ConvergenceError(f"the leading eigenvalue at k = {k:g} did not settle (history: the leading "
                                   "rate at each target)", history=leads)
        return [(p[0], p[1] + 1j * p[2]) for p in pairs[:nev]]

    def sigma(self, k: float, nev: int = 1) -> Union[complex, List[complex]]:
        """Leading growth rate(s) at ``k``, largest real part first (``nev = 1``: one complex)."""
        s = [p[0] for p in self.eigenpairs(k, nev)]
        return s[0] if nev == 1 else s

    def _sr(self, k: float) -> float:
        k = float(k)
        if k not in self._cache:
            self._cache[k] = self.sigma(k)
        return self._cache[k].real

    def curve(self, k: np.ndarray) -> dict:
        """``{"k", "sigma" (leading real part), "sigma_imag"}`` on the given k values."""
        k = np.asarray(k, dtype=float)
        s = [self.sigma(float(kk)) for kk in k]
        for kk, ss in zip(k, s):
            self._cache[float(kk)] = ss
        return {"k": k, "sigma": np.array([x.real for x in s]), "sigma_imag": np.array([x.imag for x in s])}

    def _bracket(self) -> Optional[tuple]:
        """``(k_lo, k_hi)`` with sigma(k_lo) > 0 > sigma(k_hi), or None (stable at every k scanned)."""
        if not hasattr(self, "_brk"):
            from fegran.strip.stability import sigma_min
            # scale of k_c: the steady operator's (any method; only to place the scan)
            try:
                s1 = sigma_min(self.L, self.f, self.crs, method="chebyshev")
            except ConvergenceError:          # only the scan's placement depends on it
                s1 = -1.0
            k_ref = math.sqrt(-s1) if s1 < 0 else 1.0
            ks = k_ref * np.array([0.05, 0.2, 0.5, 0.8, 0.95, 1.05, 1.2, 1.6, 2.5, 4.0])
            # upward, stopping at the first crossing: far above k_c the inertial model's leading
            # rates are a cluster of weakly damped sound modes (Re ~ -1/(2 eps)) that shift-invert
            # resolves poorly, and they carry no information on k_c
            self._brk = None
            prev = self._sr(ks[0])
            for i in range(1, len(ks)):
                cur = self._sr(ks[i])
                if prev > 0 >= cur:
                    self._brk = (ks[i - 1], ks[i])
                    break
                prev = cur
        return self._brk

    def k_c(self) -> Optional[float]:
        """``sigma(k_c) = 0`` (Brent's root in k); None where the strip is stable."""
        br = self._bracket()
        if br is None:
            return None
        return float(brentq(self._sr, br[0], br[1], xtol=1e-14, rtol=1e-15, maxiter=200))

    def k_max(self) -> tuple:
        """``(k_max, sigma_max)``: the maximum of the leading real rate over ``k > 0`` (Brent)."""
        br = self._bracket()
        hi = br[1] if br is not None else 4.0
        ks = np.linspace(hi / 40, hi, 40)
        vals = np.array([self._sr(kk) for kk in ks])
        i = int(np.argmax(vals))
        if i == 0:           # stable strip: the slowest decay is at k -> 0 (the mass branch)
            return float(ks[0]), float(vals[0])
        lo_, hi_ = ks[max(i - 1, 0)], ks[min(i + 1, len(ks) - 1)]
        r = minimize_scalar(lambda kk: -self._sr(kk), bounds=(lo_, hi_), method="bounded",
                            options={"xatol": 1e-10 * hi})
        return float(r.x), float(-r.fun)

    def modes(self, delta: float, m_max: Optional[int] = None) -> dict:
        """Admissible modes ``k_m = m pi/Delta`` (m >= 1) with their rates, and the fastest one."""
        require_positive("delta", delta)
        if m_max is None:
            kc = self.k_c()
            m_max = max(3, int(math.ceil((kc if kc else 1.0) * delta / math.pi)) + 1)
        if not (isinstance(m_max, (int, np.integer)) and m_max >= 1):
            raise ParameterError("m_max", m_max, "an integer >= 1")
        rows = []
        for m in range(1, m_max + 1):
            km = m * math.pi / delta
            s = self.sigma(km)
            rows.append({"m": m, "k": km, "sigma": s.real, "sigma_imag": s.imag})
        fastest = max(rows, key=lambda r: r["sigma"])
        return {"modes": rows, "fastest_mode": dict(fastest)}

    def nodal(self, k: Optional[float] = None) -> dict:
        """Nodal arrays on the sorted 1D nodes: ``x``, the base state and (given ``k``) the leading mode.

        ``{"x", "base": {name: array}, "mode": {name: array}, "sigma"}``; the mode (real part;
        the leading rate is real wherever we met it) is scaled so that ``max |dnt/nt_0| = 1``.
        """
        Vn, _ = self.W.sub(0).collapse()
        x = Vn.tabulate_dof_coordinates()[:, 0]
        o = np.argsort(x)
        names = getattr(self.model, "names", tuple(f"u{i}" for i in range(self.model.n_fields)))
        maps = [np.asarray(self.W.sub(i).collapse()[1], dtype=np.int32) for i in range(len(names))]
        out = {"x": x[o], "base": {nm: self.u0.x.array[mp][o] for nm, mp in zip(names, maps)}}
        if k is not None:
            (s, v), = self.eigenpairs(k, 1)
            rel = v[maps[0]] / self.u0.x.array[maps[0]]
            v = v / rel[np.argmax(np.abs(rel))]
            out["mode"] = {nm: v[mp].real[o] for nm, mp in zip(names, maps)}
            out["sigma"] = s
            if len(names) < self.model.n_fields:      # the vector field j (DG0): by cell, in x order
                Vj, mj = self.W.sub(len(names)).collapse()
                xc = Vj.tabulate_dof_coordinates()[:, 0]
                oc = np.argsort(xc)
                jj = v[np.asarray(mj, dtype=np.int32)].real.reshape(-1, 2)
                out["x_cell"] = xc[oc]
                out["mode"]["jx"], out["mode"]["jy"] = jj[oc, 0], jj[oc, 1]
        return out

    def mode_shape(self, k: float):
        """The leading eigenvector at ``k`` as nodal arrays (x sorted): ``x, dnt`` (real part, ``max |dnt| = 1``)."""
        (s, v), = self.eigenpairs(k, 1)
        Vn = self.W.sub(0).collapse()[0]
        x = Vn.tabulate_dof_coordinates()[:, 0]
        dn = v[self.map_n]
        dn = (dn / dn[np.argmax(np.abs(dn))]).real
        o = np.argsort(x)
        return x[o], dn[o]


def sigma_reduced_mobility(d: Dispersion, k: float, tau: float, xtol: float = 1e-16) -> float:
    r"""The inertial model's real growth rate at ``k`` from the *friction* model ``d`` (an independent route).

    The linearised momentum row of :class:`fegran.evolve.forms.InertialForms` about a state at rest,
    ``eps sigma dj = -D grad dP - dj``, gives ``dj = -D/(1 + eps sigma) grad dP``: at a real rate the
    inertial eigenproblem is the friction one with the mobility ``D/(1 + eps sigma)``, so

    .. math::  \sigma = \sigma_{friction}(k;\ D/(1 + \epsilon\sigma)),

    a fixed point, solved here by Brent's method on ``(0, sigma_friction(k; D))`` (an unstable ``k``: the
    rate falls with the mobility, so inertia slows the growth).  ``d`` is a friction-model
    :class:`Dispersion` (its mobility constant is changed during the solve and restored).  On a mesh
    the two differ by the DG0 projection of ``k dP`` in the inertial model (O(h^2), tests/test_dispersion.py).
    """
    if not isinstance(d.model, FrictionForms) or isinstance(d.model, InertialForms):
        raise ParameterError("d", type(d.model).__name__, "a friction-model Dispersion")
    require_positive("tau", tau)
    D0 = float(d.D)

    def sigma_f(s: float) -> float:
        d.model.D.value = D0 / (1.0 + tau * s)
        return d.sigma(k).real

    try:
        s_f = sigma_f(0.0)
        if not s_f > 0:
            raise ParameterError("k", k, f"an unstable wavenumber (sigma_friction({k:g}) = {s_f:.3g} <= 0)")
        return float(brentq(lambda s: s - sigma_f(s), 0.0, s_f, xtol=xtol, rtol=1e-13, maxiter=100))
    finally:
        d.model.D.value = D0


def tau_scan(L: float, f: float, taus, delta: Optional[float] = None, crs: Optional[CRSet] = None, D: float = 1.0,
             cells: int = 200, beta: float = 3.0, **model_options) -> dict:
    """``k_c, k_max, sigma_max`` (and with ``delta`` the admissible modes ``m pi/Delta``) of the inertial
    model at each friction time ``tau``, beside the friction model (the ``tau -> 0`` limit at fixed ``D``).

    Returns ``{"friction": row, "rows": [row per tau], "delta", "cells", ...}``, a row being
    ``{"tau", "k_c", "k_max", "sigma_max", "modes", "fastest_mode", "ranking", "seconds"}``
    (``tau`` None for the friction model); ``ranking`` lists the unstable modes' ``m``, fastest first
    (the stable ones' leading rates are, at large ``tau``, the weakly damped sound modes, ``sigma`` complex).
    """
    import time

    taus = [float(t) for t in taus]
    if not taus:
        raise ParameterError("taus", taus, "a non-empty list of friction times > 0")
    for t in taus:
        require_positive("tau", t)

    def row(model: str, tau: Optional[float], m_max: Optional[int] = None) -> dict:
        t0 = time.perf_counter()
        extra = {} if tau is None else {"tau": tau}
        d = Dispersion(L, f, crs, D=D, cells=cells, beta=beta, model=model, **model_options, **extra)
        k_c = d.k_c()
        k_m, s_m = d.k_max() if k_c else (None, None)
        r = {"model": model, "tau": tau, "k_c": k_c, "k_max": k_m, "sigma_max": s_m}
        if delta is not None:
            md = d.modes(delta, m_max)
            r.update(md)
            unst = sorted((x for x in md["modes"] if x["sigma"] > 0 and x["sigma_imag"] == 0.0),
                          key=lambda x: -x["sigma"])
            r["ranking"] = [x["m"] for x in unst]
        r["seconds"] = time.perf_counter() - t0
        log.info("dispersion %s tau = %s: k_c = %s, k_max = %s, sigma_max = %s (%.1f s)", model, tau, k_c, k_m,
                 s_m, r["seconds"])
        return r

    fr = row("friction", None)
    m_max = len(fr["modes"]) if delta is not None else None        # the same modes for every tau
    return {"L": L, "f": f, "D": D, "cells": int(cells), "beta": beta, "delta": delta,
            "crs": (crs or get_crs()).name, "friction": fr, "rows": [row("inertial", t, m_max) for t in taus]}


__all__ = ["Dispersion", "friction_model", "inertial_model", "MODEL_FORMS", "sigma_reduced_mobility", "tau_scan"]
