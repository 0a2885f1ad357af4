r"""The 2D steady problem (F20)-(F60) as one declarative object.

The physical box is :math:`[0,1]\times[0,\Delta]`; x = 0 is the elastic wall
where the cluster sits, x = 1 the driving wall.  Unknowns are the inverse
density ``z = n_c/n`` and one global scalar, the multiplier ``lam`` of the
wall condition (F40) (docs/model.md): integrating (energy2)
over the box shows that any solution satisfies the definition of ``lam`` in
(F40), so ``lam`` is a free unknown and its equation is the mass constraint
(F60).  With a test function ``v``

.. math::

    R(z,\lambda; v) = \int F(z)\,\nabla z\cdot\nabla v\,dxdy
        + \mathcal{L}\int Q(z)\,v\,dxdy
        - \mathcal{L}\lambda\int_{x=1} H(z)\,v\,dy = 0,               (F20, F30, F40)

    G(z) = \frac{1}{\Delta}\int 1/z\,dxdy - f = 0.                     (F60)

(The weak forms in ``z`` and in ``psi`` coincide, ``grad psi = F grad z``;
the zero-flux walls (F30) are natural.)

Everything lives on the **fixed reference square** ``(x, eta)`` with
``y = Delta*eta`` and ``Delta`` a dolfinx ``Constant``: ``grad = (d/dx,
(1/Delta) d/deta)``, ``dxdy = Delta dx deta`` and ``dy = Delta deta`` on x = 1.
Continuation in ``Delta`` changes one number and never remeshes; ``Delta``
(like ``lam``, ``L`` and ``f``) is wrapped in a ``ufl.variable`` so that the
derivative of any form with respect to it is one UFL differentiation
(:func:`diff_form`): the column ``dR/dlam`` now, ``dR/dDelta`` for the
tangent of a continuation later.

The class follows defcon's split: it *answers questions* (mesh, space,
parameters, residual, Jacobian blocks, functionals, initial guess); the
algorithms that use the answers live elsewhere (:mod:`fegran.steady.solver` solves
the bordered Newton system, the continuation drivers vary the parameters).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Tuple

import numpy as np
import ufl
from mpi4py import MPI
from scipy.interpolate import CubicSpline

import dolfinx.fem
import dolfinx.mesh

from fegran.base.dolfinx_compat import function_space, real_function_space
from fegran.constitutive.relations import CLOSE_PACKED_TOL, CRSet, get_crs
from fegran.base.errors import ParameterError, require_positive
from fegran.base.mesh import DRIVING_WALL, driving_wall_tags, graded_box, physical_grad
from fegran.strip.stability import solve_stability
from fegran.strip.shooting import StripState, check_f, shoot


@dataclass
class Parameter:
    """A named problem parameter (defcon style): plots and tables label themselves with ``tex``."""

    name: str
    tex: str
    constant: dolfinx.fem.Constant

    @property
    def value(self) -> float:
        return float(self.constant.value)

    @value.setter
    def value(self, v: float) -> None:
        self.constant.value = float(v)


def diff_form(form: ufl.Form, var) -> Optional[ufl.Form]:
    """Derivative of a form with respect to a ``ufl.variable`` (a scalar parameter or unknown).

    UFL's ``derivative`` accepts only Coefficients, and dolfinx 0.5.2 has no
    Real space, so scalar unknowns are Constants: we differentiate the
    integrand of each integral and drop the ones that vanish.  Returns
    ``None`` when the whole form is independent of ``var``.
    """
    from ufl.algorithms import expand_derivatives

    integrals = []
    for itg in form.integrals():
        d = expand_derivatives(ufl.diff(itg.integrand(), var))
        if not isinstance(d, ufl.constantvalue.Zero):
            integrals.append(itg.reconstruct(integrand=d))
    return ufl.Form(integrals) if integrals else None


def critical_mode_shape(problem_or_strip, npts: int = 2001) -> Callable[[np.ndarray], np.ndarray]:
    r"""``Y(x)`` of the lowest mode of (F130)-(F150), ``Y(0) = 1`` (F140), from :mod:`fegran.strip.stability`.

    The x-shape of the lateral eigenmode does not depend on ``k`` (``k^2``
    only shifts the eigenvalue of ``-d^2/dx^2 + L Q_Psi``), so this is the
    shape that destabilises every box with ``Delta > Delta_c``.  The SLEPc
    mode is sampled once on ``npts`` points and splined: evaluating the 1D
    Function point by point at every 2D dof would cost seconds on big meshes.
    """
    s = getattr(problem_or_strip, "strip", problem_or_strip)
    res = solve_stability(s.L, s.f, s.crs, state=s)
    xs = np.linspace(0.0, 1.0, npts)
    return CubicSpline(xs, res.Y_at(xs))


class SteadyProblem:
    r"""Steady states of the driven granular gas in the box ``[0,1] x [0,Delta]`` (F20)-(F60).

    Parameters
    ----------
    L, f, delta
        The paper's three parameters: ``L`` (already in the CR set's scaling,
        see :meth:`~fegran.constitutive.relations.CRSet.convert_L`), the area fraction ``f`` (F60) and the
        aspect ratio ``Delta = L_y/L_x``.
    crs
        Constitutive relations (:func:`fegran.constitutive.relations.get_crs`); the
        forms only use ``crs.ufl(z)``, never its name.
    nx, ny, beta
        Reference mesh :func:`fegran.base.mesh.graded_box` (crossed diagonals, so
        the mesh is mirror-symmetric about eta = 1/2 and the discrete problem
        keeps the pitchfork's reflection symmetry), graded toward x = 0.
    degree
        Lagrange degree of z (1 or 2).
    mesh
        Optional mesh of the reference square ``[0,1]^2`` to use instead of
        :func:`~fegran.base.mesh.graded_box` (e.g. a gmsh mesh from ``meshes/``, read with
        :func:`fegran.base.io.read_mesh`); ``nx, ny, beta`` are then ignored.
    quadrature_degree
        Quadrature degree of every form (default ``2*degree + 2``).  UFL's
        estimate for the CR expressions (square roots, quotients) is 11 for
        the P1 residual and higher for its Jacobian, which made assembly the
        dominant cost (0.3 s per Jacobian at 66k dofs) for no accuracy gain:
        with ``2p + 2`` the errors against the strip keep their orders
        ``h^(p+1)`` (L2), ``h^p`` (H1).
    z_guard
        The CR functions are evaluated at ``max(z, 1 + z_guard)``.  With the
        Grossman CRs ``Q ~ (z-1)^{1/2}`` at close packing, so ``Q'(1)`` is
        infinite and a Jacobian evaluated *at* z = 1 would be NaN; for P2 the
        interpolant can also dip below the nodal bound z >= 1 between nodes,
        where ``t(z) < 0``.  The guard changes Q (Grossman) by at most
        ``0.31 (z_guard/2)^{1/2}`` ~ 2e-6, and only where the gas is close-packed.
    """

    def __init__(self, L: float, f: float, delta: float, crs: Optional[CRSet] = None, nx: int = 64,
                 ny: int = 32, degree: int = 1, beta: float = 3.0, comm: MPI.Comm = MPI.COMM_WORLD,
                 mesh=None, quadrature_degree: Optional[int] = None, z_guard: float = 1e-10):
        self.crs = crs or get_crs()
        L = require_positive("L", L)
        f = check_f(L, f, self.crs)
        delta = require_positive("delta", delta)
        if degree not in (1, 2):
            raise ParameterError("degree", degree, "1 or 2")
        for name, n in (("nx", nx), ("ny", ny)):
            if int(n) != n or n < 2:
                raise ParameterError(name, n, "an integer >= 2")
        if not (math.isfinite(beta) and beta >= 0.0):
            raise ParameterError("beta", beta, ">= 0 (0 = uniform mesh)")
        self.comm = comm
        self.degree, self.nx, self.ny, self.beta = int(degree), int(nx), int(ny), float(beta)
        self.z_guard = float(z_guard)
        self.quadrature_degree = int(quadrature_degree) if quadrature_degree is not None else 2 * self.degree + 2

        # -- mesh and space ---------------------------------------------------
        if mesh is None:
            self.mesh = graded_box(self.nx, self.ny, self.beta, comm=comm)
        else:
            self.mesh, self.comm = mesh, mesh.comm
            self.nx = self.ny = 0             # recorded as "external mesh"
            x = mesh.geometry.x
            lo = mesh.comm.allreduce(x[:, :2].min(axis=0) if x.size else np.array([np.inf] * 2), op=MPI.MIN)
            hi = mesh.comm.allreduce(x[:, :2].max(axis=0) if x.size else np.array([-np.inf] * 2), op=MPI.MAX)
            if not (np.allclose(lo, 0.0, atol=1e-12) and np.allclose(hi, 1.0, atol=1e-12)):
                raise ParameterError("mesh", f"bounding box {lo} - {hi}", "the reference square [0,1]^2")
        self.V = function_space(self.mesh, self.degree)
        self.z = dolfinx.fem.Function(self.V, name="z")
        self.facet_tags = driving_wall_tags(self.mesh)

        # -- parameters and the scalar unknown (Constants: changing them never recompiles)
        mk = lambda v: dolfinx.fem.Constant(self.mesh, float(v))  # noqa: E731
        self.parameters: Dict[str, Parameter] = {
            "L": Parameter("L", r"\mathcal{L}", mk(L)),
            "f": Parameter("f", r"f", mk(f)),
            "delta": Parameter("delta", r"\Delta", mk(delta)),
        }
        self._lam = mk(0.0)
        self._strip: Optional[StripState] = None
        self._mode = None                                # (strip, Y) of critical_mode_shape, cached
        self._build_forms()

    # ------------------------------------------------------------------ forms
    def _build_forms(self) -> None:
        z = self.z
        v = ufl.TestFunction(self.V)
        dz = ufl.TrialFunction(self.V)
        # One ufl.variable per Constant, reused everywhere, so diff_form can find it.
        self.var = {k: ufl.variable(p.constant) for k, p in self.parameters.items()}
        self.var["lam"] = ufl.variable(self._lam)
        L, f, D, lam = self.var["L"], self.var["f"], self.var["delta"], self.var["lam"]

        x = ufl.SpatialCoordinate(self.mesh)           # (x, eta) on the reference square
        md = {"quadrature_degree": self.quadrature_degree}
        dx = ufl.Measure("dx", domain=self.mesh, metadata=md)
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.facet_tags, metadata=md)

        def grad(u):
            return physical_grad(u, D)

        zc = ufl.max_value(z, 1.0 + self.z_guard)      # see the class docstring (z_guard)
        _, F, Q, H = self.crs.ufl(zc)

        def residual(lam, v):
            """(F20) with the natural walls (F30) and the driving wall (F40); dxdy = D dx deta, dy = D deta."""
            return (F * ufl.inner(grad(z), grad(v)) + L * Q * v) * D * dx \
                - L * lam * H * v * D * ds(DRIVING_WALL)

        # (F60): f = (1/Delta) int 1/z dxdy; "- f" integrates to "- f" since the reference area is 1
        g = (1.0 / D) * (1.0 / z) * D - f
        R = residual(lam, v)
        G = g * dx
        self._residual_of, self._constraint_density, self._dx = residual, g, dx

        self.residual_ufl = R
        self.constraint_ufl = G
        self.J_zz_ufl = ufl.derivative(R, z, dz)
        self.J_zlam_ufl = diff_form(R, lam)           # column dR/dlam = -L int_{x=1} H v dy
        self.J_lamz_ufl = ufl.derivative(G, z, v)     # row dG/dz = -(1/Delta) int v/z^2 dxdy

        # Functionals.  (cmass): y measured from the box middle, y' = Delta (eta - 1/2)
        yp = D * (x[1] - 0.5)
        self._func_ufl = {
            "Yc_num": yp / z * D * dx,
            "Yc_den": D * (1.0 / z) * D * dx,
            "mass": (1.0 / D) * (1.0 / z) * D * dx,
            "t_wall": self.crs.ufl(zc)[0] * D * ds(DRIVING_WALL),
            "wall_len": D * ds(DRIVING_WALL),
        }
        self._cp_tol = dolfinx.fem.Constant(self.mesh, CLOSE_PACKED_TOL)
        self._func_ufl["close_packed_area"] = ufl.conditional(ufl.le(z, 1.0 + self._cp_tol), 1.0, 0.0) * D * dx

        # Compiled forms (JIT once; Constants change without recompiling).
        form = dolfinx.fem.form
        self.residual_form = form(R)
        self.constraint_form = form(G)
        self.J_zz_form = form(self.J_zz_ufl)
        self.J_zlam_form = form(self.J_zlam_ufl)
        self.J_lamz_form = form(self.J_lamz_ufl)
        self._func_forms = {k: form(a) for k, a in self._func_ufl.items()}
        self._lazy: Dict[str, object] = {}

    def real_space_forms(self):
        r"""(F20)-(F60) with ``lam`` a real-space unknown, as dolfinx block forms; ``None`` without a real space.

        Where the stack has a real function space ``R`` (one global dof;
        :func:`fegran.base.dolfinx_compat.real_function_space`), ``lam`` is a
        Function on ``R`` and its test function ``mu`` multiplies the mass
        constraint, so the whole Newton system is assembled by dolfinx:

        .. math::

            \begin{pmatrix} \partial_z R & \partial_\lambda R \\ \partial_z G & 0 \end{pmatrix},
            \qquad G(z;\mu) = \mu\,\Big(\frac{1}{\Delta}\int z^{-1}\,dx\,dy - f\Big).   (F60)

        The residual is the same UFL expression as ``residual_ufl``
        (one definition, with the Function in place of the Constant).
        Returns ``(lam, L, a)``: the Function, the compiled residual blocks
        ``[R, G]`` and the Jacobian blocks ``[[J_zz, J_zlam], [J_lamz, None]]``.
        """
        if "real" not in self._lazy:
            R_space = real_function_space(self.mesh)
            if R_space is None:
                self._lazy["real"] = None
            else:
                lam = dolfinx.fem.Function(R_space, name="lam")
                v, mu = ufl.TestFunction(self.V), ufl.TestFunction(R_space)
                dz, dlam = ufl.TrialFunction(self.V), ufl.TrialFunction(R_space)
                R = self._residual_of(lam, v)
                G = self._constraint_density * mu * self._dx
                form = dolfinx.fem.form
                L = form([R, G])
                a = form([[ufl.derivative(R, self.z, dz), ufl.derivative(R, lam, dlam)],
                          [ufl.derivative(G, self.z, dz), None]])
                self._lazy["real"] = (lam, L, a)
        return self._lazy["real"]

    def lazy_form(self, name: str):
        """Compiled forms that only continuation-type drivers need (JIT on first use).

        ``"dR_ddelta"``: the column ``dR/dDelta`` (tangent of a continuation in
        Delta); ``"dYc_num"``, ``"dYc_den"``: z-derivatives of the numerator and
        denominator of (cmass), for the amplitude equation ``Yc(z) = Yc*``.
        """
        if name not in self._lazy:
            v = ufl.TestFunction(self.V)
            ufl_forms = {
                "dR_ddelta": lambda: diff_form(self.residual_ufl, self.var["delta"]),
                "dYc_num": lambda: ufl.derivative(self._func_ufl["Yc_num"], self.z, v),
                "dYc_den": lambda: ufl.derivative(self._func_ufl["Yc_den"], self.z, v),
            }
            self._lazy[name] = dolfinx.fem.form(ufl_forms[name]())
        return self._lazy[name]

    # ------------------------------------------------------------ parameters
    @property
    def L(self) -> float:
        return self.parameters["L"].value

    @property
    def f(self) -> float:
        return self.parameters["f"].value

    @property
    def delta(self) -> float:
        return self.parameters["delta"].value

    @delta.setter
    def delta(self, value: float) -> None:
        """Changing Delta is one Constant: no remeshing, no recompilation."""
        self.parameters["delta"].value = require_positive("delta", value)

    @property
    def lam(self) -> float:
        """The multiplier of (F40): ``lam = int Q dxdy / int_{x=1} H dy`` at a solution."""
        return float(self._lam.value)

    @lam.setter
    def lam(self, value: float) -> None:
        self._lam.value = float(value)

    @property
    def ndofs(self) -> int:
        """Global number of unknowns: the z dofs plus the scalar lam."""
        im = self.V.dofmap.index_map
        return int(im.size_global * self.V.dofmap.index_map_bs) + 1

    # ----------------------------------------------------------- strip state
    @property
    def strip(self) -> StripState:
        """The 1D strip state Z(x) at (L, f) by shooting (cached; it does not depend on Delta)."""
        if self._strip is None or self._strip.L != self.L or self._strip.f != self.f:
            self._strip = shoot(self.L, self.f, self.crs)
        return self._strip

    def initial_guess(self, perturb: float = 0.0, mode: Optional[Callable[[np.ndarray], np.ndarray]] = None,
                      lateral: int = 1) -> None:
        r"""Set ``z`` and ``lam`` to the strip state, optionally plus the critical lateral mode.

        ``z = Z(x) + A cos(j pi eta) Y(x)/F(Z(x))``: the paper's (F120)/(F180)
        perturbation ``psi = Psi + A Y(x) cos(k y)`` with ``Y(0) = 1`` and
        ``k = j pi/Delta`` (``j = lateral``; j = 1 is the longest mode that
        fits the box with zero-flux side walls, F30), mapped to z to first
        order (``dz = dpsi/F``).
        ``mode`` is ``Y(x)``; by default the lowest eigenmode of (F130)-(F150)
        from :mod:`fegran.strip.stability` (:func:`critical_mode_shape`).  The
        start with ``-A`` is the mirror image (eta -> 1 - eta) of the start with ``A`` for odd j (for even j
        the two starts differ: density at the walls or in the middle).
        """
        s = self.strip
        A = float(perturb)
        if not math.isfinite(A):
            raise ParameterError("perturb", A, "finite")
        if int(lateral) != lateral or lateral < 0:
            raise ParameterError("lateral", lateral, "an integer >= 0")
        j = int(lateral)
        if A != 0.0 and mode is None:
            if self._mode is None or self._mode[0] is not s:
                self._mode = (s, critical_mode_shape(s))
            mode = self._mode[1]
        crs = self.crs

        def z0(x):
            Z = s.Z_at(x[0])
            if A == 0.0:
                return Z
            return Z + A * np.cos(j * np.pi * x[1]) * mode(x[0]) / crs.F(Z)

        guess = dolfinx.fem.Function(self.V)
        guess.interpolate(z0)
        n = self.V.dofmap.index_map.size_local
        zmin = self.comm.allreduce(float(guess.x.array[:n].min()) if n else np.inf, op=MPI.MIN)
        if not zmin >= 1.0:          # checked before z is touched: a rejected start changes nothing
            raise ParameterError("perturb", A, f"small enough that z >= 1 everywhere (min z = {zmin:.4g})")
        self.z.x.array[:] = guess.x.array
        self.z.x.scatter_forward()
        self.lam = s.lam

    # ----------------------------------------------------------- functionals
    def _integral(self, name: str) -> float:
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(self._func_forms[name]), op=MPI.SUM)

    def Yc(self) -> float:
        r"""Normalised lateral centre of mass (cmass), ``y`` measured from the box middle.

        ``Yc = int y' z^{-1} dxdy / (Delta int z^{-1} dxdy)``; 0 on the strip
        and mirror-antisymmetric: the pitchfork's order parameter.
        """
        return self._integral("Yc_num") / self._integral("Yc_den")

    def mass(self) -> float:
        """``(1/Delta) int 1/z dxdy`` (F60): equals f at a solution."""
        return self._integral("mass")

    def mass_error(self) -> float:
        """``|(1/Delta) int 1/z dxdy - f|``: the residual of the mass constraint (F60)."""
        return abs(self.mass() - self.f)

    def z_range(self) -> Tuple[float, float]:
        """Min and max of the z dofs over all ranks (nodal values; for P2 also edge midpoints)."""
        n = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        a = self.z.x.array[:n]
        lo = float(a.min()) if a.size else np.inf
        hi = float(a.max()) if a.size else -np.inf
        return self.comm.allreduce(lo, op=MPI.MIN), self.comm.allreduce(hi, op=MPI.MAX)

    def close_packed_dofs(self, tol: float = CLOSE_PACKED_TOL) -> int:
        """Number of z dofs at close packing (``z <= 1 + tol``): where the bound z >= 1 is active.

        Nonzero with zero :meth:`close_packed_area` means the cluster *touches*
        close packing at isolated nodes (the onset of a dead core).
        """
        n = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        return int(self.comm.allreduce(int(np.sum(self.z.x.array[:n] <= 1.0 + tol)), op=MPI.SUM))

    def close_packed_area(self, tol: float = CLOSE_PACKED_TOL) -> float:
        """Physical area (units L_x^2) where ``z <= 1 + tol``: the dead core of close packing."""
        self._cp_tol.value = float(tol)
        return self._integral("close_packed_area")

    def wall_temperature(self) -> float:
        """Mean of ``t(z)`` over the driving wall x = 1 (the scale of the output temperature)."""
        return self._integral("t_wall") / self._integral("wall_len")

    def functionals(self) -> Dict[str, Tuple[str, Callable[[], float]]]:
        """name -> (TeX label, callable): what a continuation driver records at every point."""
        return {
            "Yc": (r"Y_c", self.Yc),
            "lam": (r"\lambda", lambda: self.lam),
            "z_min": (r"z_{\min}", lambda: self.z_range()[0]),
            "z_max": (r"z_{\max}", lambda: self.z_range()[1]),
            "mass_error": (r"|\Delta^{-1}\int z^{-1} - f|", self.mass_error),
            "close_packed_area": (r"A_{\mathrm{cp}}", self.close_packed_area),
        }

    def diagnostics(self) -> Dict[str, float]:
        """All functionals plus the parameters and ``ndofs``, as plain numbers."""
        out = {"L": self.L, "f": self.f, "delta": self.delta, "degree": self.degree, "nx": self.nx,
               "ny": self.ny, "ndofs": self.ndofs}
        zmin, zmax = self.z_range()
        out.update(Yc=self.Yc(), lam=self.lam, z_min=zmin, z_max=zmax, mass_error=self.mass_error(),
                   close_packed_area=self.close_packed_area(), close_packed_dofs=self.close_packed_dofs())
        return out

    # ---------------------------------------------------------------- output
    def fields(self) -> Dict[str, Callable[[np.ndarray], np.ndarray]]:
        """Derived output fields as functions of the nodal z values (used by :mod:`fegran.base.io`).

        ``n = 1/z`` (density in units of n_c), ``T = t(z)/<t>_wall`` (the
        temperature at constant pressure, ``T ∝ t(z)`` (docs/model.md), scaled to 1 on
        average over the driving wall) and ``psi = int_1^z F`` (F20).
        """
        crs = self.crs
        tw = self.wall_temperature()
        return {
            "z": lambda zz: zz,
            "n": lambda zz: 1.0 / zz,
            "T": lambda zz: crs.t(np.maximum(zz, 1.0)) / tw,
            "psi": lambda zz: crs.psi(np.maximum(zz, 1.0)),
        }
