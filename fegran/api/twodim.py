"""The 2D steps of the study: one steady state, the continuation in Delta, every state by deflation.

As in :mod:`fegran.api.onedim`: :class:`~fegran.api.parameters.Parameters` in the paper's ``L``,
every argument checked before anything is built, a result whose ``as_dict()`` is the command's
``--json`` answer, files only into ``out``.  The results hold the solved problem and write its
fields (``to_xdmf``, ``to_vtk``).  Collective under MPI: every rank calls the step.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Optional, Sequence

from mpi4py import MPI

from fegran.api.output import BeforeWriting, PathLike, claim
from fegran.api.parameters import Parameters
from fegran.api.results import BranchResult, StateSetResult, SteadyResult
from fegran.base.errors import ConvergenceError, ParameterError, require_delta, require_positive

#: the linear-solver presets of the bordered Newton system (fegran.steady.presets.PRESETS)
SOLVERS = ("lu", "gmres-gamg", "gmres-hypre")
#: the broken branches traced from the pitchfork
BRANCHES = {"both": (+1, -1), "plus": (+1,), "minus": (-1,), "none": ()}


def _check_box(nx: int, ny: int, degree: int, beta: float) -> None:
    for name, v in (("nx", nx), ("ny", ny)):
        if v < 2:
            raise ParameterError(name, v, "an integer >= 2")
    if degree not in (1, 2):
        raise ParameterError("degree", degree, "1 or 2")
    if not (math.isfinite(beta) and 0 <= beta <= 10):
        raise ParameterError("beta", beta, "in [0, 10]")


def _check_solver(solver: str) -> None:
    if solver not in SOLVERS:
        raise ParameterError("solver", solver, " or ".join(SOLVERS))


def _check_stability(stability: str) -> Optional[str]:
    if stability not in ("quasistatic", "none"):
        raise ParameterError("stability", stability, "quasistatic or none")
    return None if stability == "none" else stability


def steady(p: Parameters, nx: int = 64, ny: int = 32, degree: int = 1, beta: float = 3.0, mesh=None,
           perturb: float = 0.0, solver: str = "lu", multiplier: str = "border", max_it: Optional[int] = None,
           out: Optional[PathLike] = None, vtk: bool = True, before_writing: BeforeWriting = None) -> SteadyResult:
    """One 2D steady state (F20)-(F60) in the box ``[0,1] x [0,Delta]`` by bordered Newton (PETSc SNES).

    Newton starts from the strip state, plus ``perturb * cos(pi eta) Y(x)/F(Z)`` (the critical mode in
    the paper's normalisation).  ``mesh``: a dolfinx mesh of the reference square, or an XDMF file
    (``fegran mesh``), instead of ``nx, ny, beta``.  With ``out``: ``steady.xdmf``, ``steady.vtu``
    (``vtk``) and ``steady.json``.  A failed solve raises
    :class:`~fegran.base.errors.ConvergenceError` (its ``result``: the failure's answer, also written
    to ``out``).  ``fegran steady``.
    """
    from fegran.base.io import read_mesh, state_functions, vtk_path, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.steady import SteadyProblem, SteadySolver, check_multiplier

    t0 = time.perf_counter()
    f, delta = p.need_f(), p.need_delta()
    _check_box(nx, ny, degree, beta)
    if not math.isfinite(perturb):
        raise ParameterError("perturb", perturb, "finite")
    _check_solver(solver)
    check_multiplier(multiplier)
    if max_it is not None and max_it < 1:
        raise ParameterError("max-it", max_it, ">= 1")
    if max_it is not None and max_it > 100000:
        raise ParameterError("max-it", max_it, "<= 100000")
    comm = MPI.COMM_WORLD
    if isinstance(mesh, (str, Path)):
        mesh = read_mesh(mesh, comm)
    problem = SteadyProblem(p.L_crs, f, delta, crs=p.relations, nx=nx, ny=ny, degree=degree, beta=beta, mesh=mesh)
    problem.initial_guess(perturb=perturb)     # may raise ParameterError (A too large): nothing written yet
    stale = claim(out, before_writing)
    options = {} if max_it is None else {"snes_max_it": max_it}
    sol = SteadySolver(problem, preset=solver, options=options, failure_dir=None if out is None else str(out),
                       multiplier=multiplier)
    common = dict(crs=p.relations.name, L_paper=p.L, perturb=perturb, solver=solver, multiplier=multiplier,
                  ksp_type=sol.ksp_type, pc_type=sol.pc_type, snes_type=sol.snes.getType(), ranks=comm.size)
    try:
        res = sol.solve()
    except ConvergenceError as e:
        # one answer even on failure, flagged converged = false; the diagnostics are those of the
        # last finite iterate (saved to e.path)
        d = problem.diagnostics()
        d.update(common, converged=False, error=str(e), residual_history=e.history, failed_iterate=e.path,
                 snes_iterations=sol.snes.getIterationNumber(), seconds_total=time.perf_counter() - t0)
        if out is not None:            # the directory describes this (failed) run, nothing else
            d["files"] = {"failed_iterate": e.path, "summary": str(Path(out) / "steady.json")}
            d["removed_previous"] = stale
            write_json_atomic(Path(out) / "steady.json", d, comm=comm)
        e.result = SteadyResult(d, problem)
        raise
    d = problem.diagnostics()
    d.update(res.as_dict())
    d.update(common, seconds_total=time.perf_counter() - t0,
             strip={"lam": problem.strip.lam, "z0": problem.strip.z0, "z1": problem.strip.z1})
    if out is not None:
        o = Path(out)
        d["files"] = {"fields": str(o / "steady.xdmf"), "summary": str(o / "steady.json")}
        d["vtk"] = str(vtk_path(o / "steady", comm)) if vtk else None
        if vtk:
            d["files"]["vtk"] = d["vtk"]
        fields = state_functions(problem)                # one state for both files
        write_state(o / "steady.xdmf", problem, functions=fields)
        if vtk:
            write_vtk(o / "steady", problem, functions=fields)
        write_json_atomic(o / "steady.json", d, comm=comm)
    return SteadyResult(d, problem, solve=res)


#: branch-table columns (CSV): the BranchPoint fields that are numbers or short strings
CSV_COLUMNS = ["branch", "sign", "delta", "Yc", "lam", "z_min", "z_max", "close_packed_area", "close_packed_dofs",
               "mass_error", "stable", "n_unstable", "sigma_min", "clusters", "y_peak", "s", "dDelta_ds",
               "fold", "snes_iterations", "mode"]


def _row(pt: dict) -> dict:
    r = {k: pt.get(k) for k in CSV_COLUMNS if k in pt}
    r["sigma_min"] = pt["sigma"][0] if pt.get("sigma") else None
    return r


def _write_csv(path: Path, rows, comm) -> None:
    import csv

    from fegran.base.atomic import atomic_path
    from fegran.base.jsonutil import jsonable

    with atomic_path(path, comm) as tmp:
        if comm.rank == 0:
            with open(tmp, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
                w.writeheader()
                for r in rows:
                    w.writerow({k: ("" if v is None else v) for k, v in jsonable(r).items()})


def continuation(p: Parameters, delta_stop: float, nx: int = 48, ny: int = 16, degree: int = 1, beta: float = 3.0,
                 branches: str = "both", ds: float = 0.05, ds_max: float = 0.5, max_delta_step: float = 0.1,
                 max_steps: int = 500, yc_first: float = 0.004, stability: str = "quasistatic", wnl: bool = False,
                 solver: str = "lu", out: Optional[PathLike] = None, vtk: bool = True,
                 before_writing: BeforeWriting = None) -> BranchResult:
    """Continuation in Delta from ``p.delta`` to ``delta_stop`` through the symmetry-breaking pitchfork.

    The strip branch by pseudo-arclength with the stability of every point, the pitchfork
    ``delta_bif``, then the mirror branches ``+Yc``/``-Yc`` (``branches``: ``"both"``, ``"plus"``,
    ``"minus"``, ``"none"``), folds passed.  With ``out``: ``branch.csv``, ``branch.json``,
    ``branch.png`` (``wnl``: with the MT420 curve), the end states as XDMF and VTK.  ``failed``:
    a branch stopped at the smallest step (the command's exit code 3).  ``fegran continue``.
    """
    from fegran.continuation.driver import DeltaContinuation
    from fegran.base.io import remove_vtk, state_functions, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.steady import SteadyProblem
    from fegran.strip.stability import solve_stability

    t0 = time.perf_counter()
    f = p.need_f()
    a = p.need_delta("delta-start")
    b = require_delta("delta-stop", require_positive("delta-stop", delta_stop))
    if not b > a:
        raise ParameterError("delta-stop", b, f"> delta-start = {a:g}")
    _check_box(nx, ny, degree, beta)
    for name, v in (("ds", ds), ("ds-max", ds_max), ("max-delta-step", max_delta_step), ("yc-first", yc_first)):
        require_positive(name, v)
    if ds > ds_max:
        raise ParameterError("ds", ds, f"<= ds-max = {ds_max:g}")
    if not 0 < yc_first < 0.5:
        raise ParameterError("yc-first", yc_first, "in (0, 0.5) (|Yc| <= 1/2 for any density)")
    if max_steps < 1:
        raise ParameterError("max-steps", max_steps, ">= 1")
    if max_steps > 100000:
        raise ParameterError("max-steps", max_steps, "<= 100000")
    if branches not in BRANCHES:
        raise ParameterError("branches", branches, " or ".join(sorted(BRANCHES)))
    _check_solver(solver)
    stab = _check_stability(stability)
    claim(out, before_writing)
    comm = MPI.COMM_WORLD
    crs, L = p.relations, p.L_crs
    one_d = solve_stability(L, f, crs)            # the independent 1D reference, pi/k_c
    problem = SteadyProblem(L, f, a, crs=crs, nx=nx, ny=ny, degree=degree, beta=beta)
    driver = DeltaContinuation(problem, preset=solver, ds=ds, ds_max=ds_max, max_delta_step=max_delta_step,
                               max_steps=max_steps, stability=stab, yc_first=yc_first)
    res = driver.run(a, b, branches=BRANCHES[branches])
    points = [pt.as_dict() for pt in res.all_points()]
    dc = one_d.delta_c
    d = {
        "L": L, "L_paper": p.L, "f": f, "crs": crs.name, "nx": nx, "ny": ny,
        "degree": degree, "ndofs": problem.ndofs, "ranks": comm.size,
        "delta_start": a, "delta_stop": b,
        "delta_bif": res.delta_bif, "delta_c_1d": dc,
        "delta_bif_rel_error": (None if (res.delta_bif is None or dc is None) else res.delta_bif / dc - 1.0),
        "sigma_min_1d": one_d.sigma_min,
        "pitchfork": None if res.pitchfork is None else res.pitchfork.as_dict(),
        "branches": [{k: v for k, v in br.as_dict().items() if k != "points"} | {"n_points": len(br.points)}
                     for br in [res.strip] + res.branches],
        "branch": points,
    }
    failed = any(br.status == "step-size underflow" for br in [res.strip] + res.branches)
    if out is not None:
        o = Path(out)
        files = {"csv": str(o / "branch.csv"), "json": str(o / "branch.json"), "png": str(o / "branch.png")}
        _write_csv(o / "branch.csv", [_row(pt) for pt in points], comm)
        written = {}
        for br in res.branches:
            if br.end_state is not None:
                driver.set_state(br.end_state)
                name = "end_plus" if br.sign > 0 else "end_minus"
                fields = state_functions(problem)        # one state for both files
                files[name] = str(write_state(o / f"{name}.xdmf", problem, functions=fields))
                if vtk:
                    written[name] = files[name + "_vtk"] = str(write_vtk(o / name, problem, functions=fields))
        for name in ("end_plus", "end_minus"):
            if name not in written:
                remove_vtk(o / name, comm)                  # no VTK file of an earlier run beside this one
        d["vtk"] = written if vtk else None
        if comm.rank == 0:
            from fegran.figures.branch import branch_png

            coef = None
            if wnl and dc is not None:
                from fegran.wnl.coefficients import wnl_coefficients

                coef = wnl_coefficients(L, f, crs).yc_coefficient
            title = f"L = {p.L:g} ({crs.name}), f = {f:g}, P{degree} {nx}x{ny}"
            branch_png(res, o / "branch.png", delta_c_1d=dc, wnl_coefficient=coef, title=title)
        d["files"] = files
    d["seconds"] = time.perf_counter() - t0
    if out is not None:
        write_json_atomic(Path(out) / "branch.json", d, comm=comm)
    return BranchResult(d, res, driver, failed)


def selection_verdict(states, delta: float, tol: float) -> dict:
    """Which states are stable, and whether they are exactly the corner-island mirror pair (the paper's claim)."""
    stable = [s for s in states if s.stable]
    corner = [s.index for s in stable if s.corner_island(delta, tol)]
    return {"stable_states": [s.index for s in stable], "corner_island_states": corner,
            "corner_island_only_stable": bool(stable) and len(corner) == len(stable),
            "unknown_stability": [s.index for s in states if s.stable is None]}


def states(p: Parameters, nx: int = 16, ny: int = 16, degree: int = 1, beta: float = 3.0,
           j_max: Optional[int] = None, amplitudes: Sequence[float] = (0.1, 0.3), max_per_guess: int = 4,
           stability: str = "quasistatic", solver: str = "lu", out: Optional[PathLike] = None, vtk: bool = True,
           before_writing: BeforeWriting = None) -> StateSetResult:
    """Every steady state at ``(L, f, Delta)`` by deflated Newton, mirror images included.

    Guesses: the strip, and the strip plus ``A cos(j pi eta) Y(x)/F(Z)`` for ``j = 1 .. j_max``, both
    signs of each ``amplitudes``.  ``corner_island_only_stable``: the stable states are exactly one
    mirror pair of single corner islands.  With ``out``: ``states.json`` and each state as
    ``state_<i>.xdmf`` / ``.vtu``.  No guess converging raises
    :class:`~fegran.base.errors.ConvergenceError` (its ``result``: the failure's answer).
    ``fegran states``.
    """
    from fegran.base.io import state_functions, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.continuation.states import StateSearch
    from fegran.steady import SteadyProblem

    t0 = time.perf_counter()
    f, delta = p.need_f(), p.need_delta()
    _check_box(nx, ny, degree, beta)
    if j_max is not None and not 0 <= j_max <= 64:
        raise ParameterError("j-max", j_max, "in [0, 64]")
    amps = [float(x) for x in amplitudes]
    for x in amps:
        if not (math.isfinite(x) and 0 < x <= 100):
            raise ParameterError("amplitudes", x, "in (0, 100]")
    if not 1 <= max_per_guess <= 100:
        raise ParameterError("max-per-guess", max_per_guess, "in [1, 100]")
    _check_solver(solver)
    stab = _check_stability(stability)
    comm = MPI.COMM_WORLD
    problem = SteadyProblem(p.L_crs, f, delta, crs=p.relations, nx=nx, ny=ny, degree=degree, beta=beta)
    removed = claim(out, before_writing)
    search = StateSearch(problem, preset=solver, j_max=j_max, amplitudes=amps, max_per_guess=max_per_guess,
                         stability=stab)
    common = {"L": p.L_crs, "L_paper": p.L, "f": f, "delta": delta, "crs": p.relations.name, "nx": nx,
              "ny": ny, "degree": degree, "ndofs": problem.ndofs, "ranks": comm.size,
              "delta_c_1d": search.delta_c_1d, "j_max": search.j_max}
    try:
        res = search.run()
    except ConvergenceError as e:
        d = dict(common, converged=False, error=str(e), residual_history=e.history, states=[],
                 attempts=search.attempts, seconds=time.perf_counter() - t0)
        if out is not None:
            d["files"] = {"summary": str(Path(out) / "states.json")}
            write_json_atomic(Path(out) / "states.json", d, comm=comm)
        e.result = StateSetResult(d, None, search)
        raise
    tol = delta / ny                     # a cluster within one cell of a wall is a corner cluster
    d = dict(common, converged=True, n_states=len(res.states), states=[s.as_dict() for s in res.states],
             **selection_verdict(res.states, delta, tol), attempts=res.attempts,
             search_seconds=res.seconds, removed_previous=removed)
    if out is not None:
        o = Path(out)
        files = {"summary": str(o / "states.json")}
        for s, rec in zip(res.states, d["states"]):
            search.set_state(s)
            name = f"state_{s.index:02d}"
            fields = state_functions(problem)
            rec["file"] = str(write_state(o / f"{name}.xdmf", problem, functions=fields))
            if vtk:
                rec["vtk"] = str(write_vtk(o / name, problem, functions=fields))
        d["files"] = files
    d["seconds"] = time.perf_counter() - t0
    if out is not None:
        write_json_atomic(Path(out) / "states.json", d, comm=comm)
    return StateSetResult(d, res, search)
