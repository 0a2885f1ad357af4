"""The 1D steps of the study: the strip state, its stability, C and B, sigma(k), the (L, f) phase diagram.

Each step takes :class:`~fegran.api.parameters.Parameters` (the paper's ``L``), checks every
argument before computing (``ParameterError`` in the command line's words) and returns a
:class:`~fegran.api.results.Result` whose ``as_dict()`` is the ``--json`` answer of the command of
the same name.  A step that writes files does so only into ``out`` (``None``: no file).
"""
from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from fegran.api.output import BeforeWriting, PathLike, claim, head
from fegran.api.parameters import Parameters
from fegran.api.results import Result
from fegran.base.errors import ConvergenceError, ParameterError, require_delta, require_finite

log = logging.getLogger("fegran")


def _check_cells(cells: int) -> None:
    if cells < 4:
        raise ParameterError("cells", cells, "an integer >= 4 (cells of the 1D mesh)")
    if cells > 200000:
        raise ParameterError("cells", cells, "<= 200000 (cells of the 1D mesh)")


def _check_choice(name: str, value, choices: Sequence) -> None:
    if value not in choices:
        raise ParameterError(name, value, " or ".join(str(c) for c in choices))


def strip(p: Parameters, method: str = "shooting", cells: int = 200, degree: int = 2) -> Result:
    """The strip state Z(x) of (F20)-(F60) at ``(L, f)``, by shooting or by finite elements (``method="fe"``).

    ``raw`` is the :class:`~fegran.strip.shooting.StripState` (``Z_at(x)``, ``Psi_at(x)``);
    ``fegran strip``.
    """
    f = p.need_f()
    _check_choice("method", method, ("shooting", "fe"))
    _check_cells(cells)
    _check_choice("degree", degree, (1, 2))
    crs, L = p.relations, p.L_crs
    if method == "fe":
        from fegran.strip.fe import solve_strip_fe

        st = solve_strip_fe(L, f, crs, cells=cells, degree=degree)
        extra = {"cells": cells, "degree": degree, "newton_steps": st.newton_steps}
    else:
        from fegran.strip.shooting import shoot

        st = shoot(L, f, crs)
        extra = {}
    out = head(p)
    out.update({k: v for k, v in st.as_dict().items() if k not in ("L", "crs")})
    out.update(extra)
    return Result("strip", out, raw=st)


def stability(p: Parameters, cells: int = 200, degree: int = 2) -> Result:
    """The smallest eigenvalue of (F130)-(F150) on the FE strip; ``k_c``, ``Delta_c = pi/k_c`` (null when stable).

    ``fegran stability``; ``raw`` is the :class:`~fegran.strip.stability.StabilityResult`.
    """
    from fegran.strip.stability import solve_stability

    f = p.need_f()
    _check_cells(cells)
    _check_choice("degree", degree, (1, 2))
    r = solve_stability(p.L_crs, f, p.relations, cells=cells, degree=degree)
    out = head(p)
    out.update({k: v for k, v in r.as_dict().items() if k not in ("L", "crs")})
    return Result("stability", out, raw=r)


def stability_curve(p: Parameters, n: int = 40, cells: int = 200, degree: int = 2, out: Optional[PathLike] = None,
                    before_writing: BeforeWriting = None) -> Result:
    """The instability interval ``(f1, f2)`` and ``Delta_c(f)`` at fixed ``L`` (the paper's Fig. 1, left).

    With ``out``: ``marginal_curve_<crs>_L<L>.png`` and ``.json`` there.  ``fegran stability-curve``.
    """
    _check_cells(cells)
    _check_choice("degree", degree, (1, 2))
    if n < 2:
        raise ParameterError("n", n, "an integer >= 2 (points of f)")
    if n > 10000:
        raise ParameterError("n", n, "<= 10000 (points of f)")
    claim(out, before_writing)
    from fegran.strip.stability import marginal_curve

    crs = p.relations
    mc = marginal_curve(p.L_crs, crs, n=n, cells=cells, degree=degree)
    res = head(p)
    res.update({k: v for k, v in mc.as_dict().items() if k not in ("L", "crs")})
    res["png"] = None
    if out is not None:
        from fegran.base.jsonutil import write_json_atomic
        from fegran.figures.base import marginal_curve_png

        stem = f"marginal_curve_{crs.name}_L{p.L:g}"
        res["png"] = str(marginal_curve_png(mc, Path(out) / f"{stem}.png", L_paper=float(p.L)))
        write_json_atomic(Path(out) / f"{stem}.json", res)            # strict JSON, atomic
    return Result("stability_curve", res, raw=mc)


def _n_x(n_x: Optional[int]) -> int:
    from fegran.wnl.coefficients import N_X_DEFAULT

    n = N_X_DEFAULT if n_x is None else int(n_x)
    if n < 8:
        raise ParameterError("n-x", n, ">= 8")
    if n > 4096:
        raise ParameterError("n-x", n, "<= 4096")
    return n


def wnl(p: Parameters, method: str = "ivp", n_x: Optional[int] = None, check: bool = False) -> Result:
    """The weakly nonlinear coefficients C, B of (MT420) at ``(L, f)`` and the bifurcation's direction.

    ``method``: ``"ivp"`` (initial-value problems and quadrature) or ``"chebyshev"`` (collocation and
    the discrete Fredholm adjoint); ``check`` adds the other route and the Fourier-Galerkin fit of C.
    ``fegran wnl``; ``raw`` is the :class:`~fegran.wnl.coefficients.WNLResult`.
    """
    from fegran.wnl.coefficients import galerkin_check, wnl_coefficients

    f = p.need_f()
    _check_choice("method", method, ("ivp", "chebyshev"))
    n_x = _n_x(n_x)
    crs, L = p.relations, p.L_crs
    r = wnl_coefficients(L, f, crs, method=method, n_x=n_x)
    out = r.as_dict()
    out["L_paper"] = float(p.L)
    if check:
        other = "chebyshev" if method == "ivp" else "ivp"
        r2 = wnl_coefficients(L, f, crs, method=other, n_x=n_x)
        g = galerkin_check(L, f, crs, n_modes=4, n_x=n_x)
        out["check"] = {f"C_{other}": r2.C, f"rel_diff_{other}": (r2.C - r.C) / abs(r.C),
                        "C_galerkin": g.C, "rel_diff_galerkin": (g.C - r.C) / abs(r.C),
                        "kc2_galerkin": g.kc2, "galerkin_modes": g.n_modes, "galerkin_n_x": g.n_x}
    return Result("wnl", out, raw=r)


def wnl_curve(p: Parameters, n: int = 41, method: str = "chebyshev", n_x: Optional[int] = None,
              delta_match: float = 1.28, f_mark: float = 0.0378, out: Optional[PathLike] = None, png: bool = True,
              before_writing: BeforeWriting = None) -> Result:
    """B(f), C(f), Delta_c(f) across the instability interval, the zeros of B, the matched f* (the paper's Fig. 1).

    The matched ``f*`` solve ``Delta_c(f*) = delta_match`` (both sides).  With ``out`` and ``png``:
    ``wnl_curve_<crs>_L<L>.png``.  ``fegran wnl-curve``.
    """
    from fegran.strip.stability import delta_c_crossings, instability_interval
    from fegran.wnl.coefficients import B_curve, wnl_coefficients

    _check_choice("method", method, ("ivp", "chebyshev"))
    n_x = _n_x(n_x)
    if n < 3:
        raise ParameterError("n", n, ">= 3")
    if n > 10000:
        raise ParameterError("n", n, "<= 10000")
    if not (math.isfinite(delta_match) and delta_match > 0):
        raise ParameterError("delta-match", delta_match, "> 0 (finite)")
    if not math.isfinite(f_mark):
        raise ParameterError("f-mark", f_mark, "finite")
    write = png and out is not None
    if write:
        claim(out, before_writing)
    crs, L = p.relations, p.L_crs
    iv = instability_interval(L, crs, method="chebyshev", n_x=n_x)
    if iv is None:
        raise ParameterError("L", p.L, "large enough for an instability interval (the strip is stable at every f)")
    cur = B_curve(L, crs, n=n, method=method, n_x=n_x, interval=iv)
    stars = []
    # the one f* finder (as in ``fegran reproduce``), here on the collocation sigma_min
    f_star = delta_c_crossings(L, delta_match, crs, method="chebyshev", interval=iv, n_x=n_x)
    if not f_star:
        log.info("no matched f*: min Delta_c > %g", delta_match)
    for fs in f_star:
        r = wnl_coefficients(L, fs, crs, method=method, n_x=n_x)
        stars.append({"f": fs, "delta_c": r.delta_c, "C": r.C, "B": r.B, "bifurcation": r.bifurcation,
                      "yc_coefficient": r.yc_coefficient})
    path = None
    if write:
        from fegran.figures.base import plot_wnl_curve

        name = f"wnl_curve_{crs.name}_L{p.L:g}.png"
        path = plot_wnl_curve(cur, os.path.join(out, name), f_mark=f_mark, f_star=[s["f"] for s in stars],
                              delta_star=delta_match,
                              title=f"L = {p.L:g}, {crs.name} CRs (scaled L = {L:.6g}); green: B > 0")
    d = cur.as_dict()
    res = {"L_paper": float(p.L), "L": L, "crs": crs.name, "method": cur.method,
           "instability_interval": list(iv), "f": d["f"], "B": d["B"], "C": d["C"], "kc": d["kc"],
           "delta_c": d["delta_c"], "zeros": cur.zeros,
           "supercritical": [list(t) for t in cur.supercritical],
           "subcritical": [list(t) for t in cur.subcritical],
           "f_star": stars,
           "f_star_supercritical": [s["f"] for s in stars if s["B"] > 0],
           "png": path, "seconds": cur.seconds}
    return Result("wnl_curve", res, raw=cur)


#: the friction time of ``model="inertial"`` when ``tau`` is not given (EvolveConfig's default)
TAU_DEFAULT = 1000.0

_TAUS = "a comma-separated list of 1 to 40 friction times in [1e-6, 1e8]"


def dispersion(p: Parameters, model: str = "friction", tau: Optional[float] = None, D: float = 1.0,
               k_max: Optional[float] = None, nk: int = 61, m_max: Optional[int] = None, cells: int = 400,
               beta: float = 3.0, tau_scan: Optional[Sequence[float]] = None, out: Optional[PathLike] = None,
               before_writing: BeforeWriting = None) -> Result:
    """Growth rates sigma(k) of lateral modes cos(k y) of the strip, in the time-dependent model linearised.

    ``model``: ``"friction"`` or ``"inertial"`` (friction time ``tau``, default 1000).  With
    ``p.delta``: the admissible modes ``m pi/Delta`` and the fastest one.  ``tau_scan`` (inertial):
    ``k_c, k_max, sigma_max`` at each friction time beside the friction model.  With ``out``:
    ``dispersion.json``, ``dispersion.png`` (and ``dispersion_tau.png``).  A solver failure raises
    :class:`~fegran.base.errors.ConvergenceError` whose ``result`` is the failure's answer.
    ``fegran dispersion``.
    """
    t0 = time.perf_counter()
    f = p.need_f()
    require_finite("D", D, 1e-8, 1e6, "in [1e-8, 1e6] (friction mobility)")
    if not (isinstance(cells, (int, np.integer)) and 4 <= cells <= 20000):
        raise ParameterError("cells", cells, "an integer in [4, 20000] (cells of the 1D mesh)")
    require_finite("beta", beta, 0.0, 10.0, "in [0, 10] (x-grading)")
    if k_max is not None:
        require_finite("k-max", k_max, 1e-6, 1e4, "in [1e-6, 1e4]")
    if not (2 <= nk <= 2000):
        raise ParameterError("nk", nk, "an integer in [2, 2000] (points of k)")
    delta = p.delta
    if delta is not None:
        require_delta("delta", delta)
    if m_max is not None and not (1 <= m_max <= 1000):
        raise ParameterError("m-max", m_max, "an integer in [1, 1000]")
    if m_max is not None and delta is None:
        raise ParameterError("m-max", m_max, "given only with --delta")
    _check_choice("model", model, ("friction", "inertial"))
    if tau is not None:
        if model != "inertial":
            raise ParameterError("tau", tau, "given only with --model inertial (the friction time of its momentum)")
        require_finite("tau", tau, 1e-6, 1e8, "in [1e-6, 1e8] (friction time, units of t_0)")
    if tau_scan is not None:
        if model != "inertial":
            raise ParameterError("tau-scan", tau_scan, "given only with --model inertial")
        tau_scan = [float(t) for t in tau_scan]
        if not 1 <= len(tau_scan) <= 40:
            raise ParameterError("tau-scan", tau_scan, _TAUS)
        tau_scan = [require_finite("tau-scan", t, 1e-6, 1e8, _TAUS) for t in tau_scan]
    tau = (TAU_DEFAULT if tau is None else float(tau)) if model == "inertial" else None
    claim(out, before_writing)
    crs, L = p.relations, p.L_crs
    try:
        return _dispersion(p, f, crs, L, model, tau, D, k_max, nk, m_max, cells, beta, tau_scan, out, t0)
    except ConvergenceError as e:       # the failure and its history, as the command prints it (exit 3)
        e.result = Result("dispersion", {"converged": False, "error": str(e), "history": e.history, "L": float(p.L),
                                         "f": f, "crs": crs.name, "model": model, "tau": tau})
        raise


def _dispersion(p, f, crs, L, model, tau, D, k_max, nk, m_max, cells, beta, tau_scan, out, t0) -> Result:
    from fegran.evolve.dispersion import Dispersion

    d = Dispersion(L, f, crs, D=D, cells=cells, beta=beta, model=model, **({"tau": tau} if tau is not None else {}))
    k_c = d.k_c()
    k_top = k_max if k_max is not None else (1.5 * k_c if k_c else 5.0)
    ks = np.linspace(0.0, k_top, nk)
    cv = d.curve(ks)
    k_m, s_m = d.k_max()
    res = {"converged": True, "L": float(p.L), "L_crs": L, "f": f, "crs": crs.name, "D": D,
           "model": model, "tau": tau, "cells": cells,
           "beta": beta, "k": cv["k"].tolist(), "sigma": cv["sigma"].tolist(),
           "sigma_imag": cv["sigma_imag"].tolist(), "k_c": k_c, "delta_c": (math.pi / k_c) if k_c else None,
           "k_max": k_m if k_c else None, "sigma_max": s_m if k_c else None,
           "sigma_k0": cv["sigma"][0] if ks[0] == 0.0 else None,
           "strip_residual": d.steady_residual, "q_active": d.q_active}
    if p.delta is not None:
        md = d.modes(p.delta, m_max)
        res.update({"delta": p.delta, "modes": md["modes"], "fastest_mode": md["fastest_mode"]})
    else:
        res.update({"modes": None, "fastest_mode": None})
    res["png"] = None
    if out is not None:
        from fegran.figures.dispersion import dispersion_png

        res["png"] = str(dispersion_png(res, Path(out) / "dispersion.png"))
    res["tau_scan"] = None
    if tau_scan is not None:
        from fegran.evolve.dispersion import tau_scan as scan_taus

        scan = scan_taus(L, f, tau_scan, delta=p.delta, crs=crs, D=D, cells=cells, beta=beta)
        scan["png"] = None
        if out is not None:
            from fegran.figures.dispersion import tau_scan_png

            scan["png"] = str(tau_scan_png(scan, Path(out) / "dispersion_tau.png"))
        res["tau_scan"] = scan
    res["wall_time"] = time.perf_counter() - t0
    res["json_file"] = None
    if out is not None:
        from fegran.base.jsonutil import write_json_atomic

        res["json_file"] = str(Path(out) / "dispersion.json")
        write_json_atomic(Path(out) / "dispersion.json", res)
    return Result("dispersion", res, raw=d)


def phase_diagram(p: Optional[Parameters] = None, L_min: float = 1e2, L_max: float = 1e6, nL: int = 30,
                  nf: int = 24, delta_c: Sequence[float] = (1.28, 2, 3, 5, 8), wnl_method: str = "chebyshev",
                  out: Optional[PathLike] = None, png: bool = True, before_writing: BeforeWriting = None) -> Result:
    """The (L, f) phase diagram of the strip state: infeasible, stable, super- and subcritical, Delta_c contours.

    Only the CR set of ``p`` is used (default Grossman); ``L`` runs over a log grid of ``nL`` values
    in ``[L_min, L_max]`` (the paper's L).  With ``out``: ``phase_diagram_<crs>.json``, the PNG, and
    ``out/cache/phase/`` (one record per point: a rerun resumes).  Under ``mpirun -n N`` the L values
    are split over the ranks; every rank returns the whole diagram.  ``fegran phase-diagram``.
    """
    from mpi4py import MPI

    from fegran.wnl.phase import PhaseSettings, compute_diagram

    p = Parameters() if p is None else p
    from fegran.constitutive.relations import A_GROSSMAN

    s = PhaseSettings(crs=p.crs, a=A_GROSSMAN if p.a is None else float(p.a), L_min=L_min,
                      L_max=L_max, nL=nL, nf=nf, levels=tuple(delta_c), wnl_method=wnl_method)
    claim(out, before_writing)
    d = compute_diagram(s, cache_dir=None if out is None else Path(out) / "cache" / "phase")
    comm = MPI.COMM_WORLD
    res = None
    if d is not None:                 # rank 0 holds the diagram
        res = d.as_dict()
        stem = f"phase_diagram_{s.crs}"
        res["png"] = None
        res["json"] = None
        if out is not None:
            from fegran.base.jsonutil import write_json_atomic

            if png:
                from fegran.figures.phase import phase_diagram_png

                res["png"] = str(phase_diagram_png(res, Path(out) / f"{stem}.png"))
            res["json"] = os.path.abspath(Path(out) / f"{stem}.json")
            write_json_atomic(Path(out) / f"{stem}.json", res)
    if comm.size > 1:
        res = comm.bcast(res, root=0)
    return Result("phase_diagram", res, raw=d)
