"""``fegran dispersion``: growth rates sigma(k) of lateral modes cos(k y) of the strip.

The time-dependent model of ``fegran evolve`` (``--model friction``, the default, or
``--model inertial --tau EPS``) linearised about its discrete strip on the graded 1D
mesh (:class:`fegran.evolve.dispersion.Dispersion`).  Prints ``k, sigma, sigma_imag`` on
a grid of ``k`` in ``[0, --k-max]``, the zero crossing ``k_c`` (null where the strip is
stable), ``k_max, sigma_max`` and, with ``--delta``, the admissible modes ``m pi/Delta``
with their rates and the fastest one; writes ``dispersion.png`` and ``dispersion.json``
into ``--out``.  ``--tau-scan T1,T2,..`` (inertial) adds ``k_c, k_max, sigma_max`` and the
ranking of the modes at each friction time beside the friction model
(:func:`fegran.evolve.dispersion.tau_scan`) and writes ``dispersion_tau.png``.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def _check(args):
    from fegran.base.errors import ParameterError
    from fegran.cli.guard import check_out_dir, require_delta, require_finite
    from fegran.strip.shooting import check_f

    crs, L = crs_and_L(args)
    check_f(L, args.f, crs)
    require_finite("D", args.D, 1e-8, 1e6, "in [1e-8, 1e6] (friction mobility)")
    if not (isinstance(args.cells, int) and 4 <= args.cells <= 20000):
        raise ParameterError("cells", args.cells, "an integer in [4, 20000] (cells of the 1D mesh)")
    require_finite("beta", args.beta, 0.0, 10.0, "in [0, 10] (x-grading)")
    if args.k_max is not None:
        require_finite("k-max", args.k_max, 1e-6, 1e4, "in [1e-6, 1e4]")
    if not (2 <= args.nk <= 2000):
        raise ParameterError("nk", args.nk, "an integer in [2, 2000] (points of k)")
    if args.delta is not None:
        require_delta("delta", args.delta)
    if args.m_max is not None and not (1 <= args.m_max <= 1000):
        raise ParameterError("m-max", args.m_max, "an integer in [1, 1000]")
    if args.m_max is not None and args.delta is None:
        raise ParameterError("m-max", args.m_max, "given only with --delta")
    if args.model not in ("friction", "inertial"):
        raise ParameterError("model", args.model, "friction or inertial")
    if args.tau is not None:
        if args.model != "inertial":
            raise ParameterError("tau", args.tau, "given only with --model inertial (the friction time of its momentum)")
        require_finite("tau", args.tau, 1e-6, 1e8, "in [1e-6, 1e8] (friction time, units of t_0)")
    if args.tau_scan is not None:
        if args.model != "inertial":
            raise ParameterError("tau-scan", args.tau_scan, "given only with --model inertial")
        args.tau_scan = parse_taus(args.tau_scan)
    check_out_dir("out", args.out)
    return crs, L


#: the friction time of --model inertial when --tau is not given (EvolveConfig's default)
TAU_DEFAULT = 1000.0


def parse_taus(text: str) -> list:
    """``"0.01,1,1e3"`` -> ``[0.01, 1.0, 1000.0]``, each in [1e-6, 1e8], at most 40, else ParameterError."""
    from fegran.base.errors import ParameterError
    from fegran.cli.guard import require_finite

    allowed = "a comma-separated list of 1 to 40 friction times in [1e-6, 1e8]"
    try:
        taus = [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise ParameterError("tau-scan", text, allowed) from None
    if not 1 <= len(taus) <= 40:
        raise ParameterError("tau-scan", text, allowed)
    return [require_finite("tau-scan", t, 1e-6, 1e8, allowed) for t in taus]


def cmd_dispersion(args) -> int:
    crs, L = _check(args)
    import time

    from fegran.base.errors import ConvergenceError
    from fegran.cli.guard import lock_out, remove_previous

    t0 = time.perf_counter()
    out = Path(args.out)
    lock_out(out)
    remove_previous(out, ["dispersion.json", "dispersion.png", "dispersion_tau.png"])     # no file of an earlier run stays
    try:
        return _compute(args, crs, L, out, t0)
    except ConvergenceError as e:       # one JSON object with the failure and its history (exit 3)
        emit(args, {"converged": False, "error": str(e), "history": e.history, "L": float(args.L), "f": args.f,
                    "crs": crs.name, "model": args.model, "tau": _tau(args)}, human=lambda r: f"not converged: {r['error']}")
        return 3


def _compute(args, crs, L, out, t0) -> int:
    import time

    import numpy as np

    from fegran.base.jsonutil import write_json_atomic
    from fegran.evolve.dispersion import Dispersion

    tau = _tau(args)
    d = Dispersion(L, args.f, crs, D=args.D, cells=args.cells, beta=args.beta, model=args.model,
                   **({"tau": tau} if tau is not None else {}))
    k_c = d.k_c()
    k_top = args.k_max if args.k_max is not None else (1.5 * k_c if k_c else 5.0)
    ks = np.linspace(0.0, k_top, args.nk)
    cv = d.curve(ks)
    k_m, s_m = d.k_max()
    res = {"converged": True, "L": float(args.L), "L_crs": L, "f": args.f, "crs": crs.name, "D": args.D,
           "model": args.model, "tau": tau, "cells": args.cells,
           "beta": args.beta, "k": cv["k"].tolist(), "sigma": cv["sigma"].tolist(),
           "sigma_imag": cv["sigma_imag"].tolist(), "k_c": k_c, "delta_c": (math.pi / k_c) if k_c else None,
           "k_max": k_m if k_c else None, "sigma_max": s_m if k_c else None,
           "sigma_k0": cv["sigma"][0] if ks[0] == 0.0 else None,
           "strip_residual": d.steady_residual, "q_active": d.q_active}
    if args.delta is not None:
        md = d.modes(args.delta, args.m_max)
        res.update({"delta": args.delta, "modes": md["modes"], "fastest_mode": md["fastest_mode"]})
    else:
        res.update({"modes": None, "fastest_mode": None})
    from fegran.figures.dispersion import dispersion_png

    res["png"] = str(dispersion_png(res, out / "dispersion.png"))
    res["tau_scan"] = None
    if args.tau_scan is not None:
        from fegran.evolve.dispersion import tau_scan
        from fegran.figures.dispersion import tau_scan_png

        scan = tau_scan(L, args.f, args.tau_scan, delta=args.delta, crs=crs, D=args.D, cells=args.cells,
                        beta=args.beta)
        scan["png"] = str(tau_scan_png(scan, out / "dispersion_tau.png"))
        res["tau_scan"] = scan
    res["wall_time"] = time.perf_counter() - t0
    res["json_file"] = str(out / "dispersion.json")
    write_json_atomic(out / "dispersion.json", res)
    emit(args, res, human=lambda r: (f"k_c = {r['k_c']}, k_max = {r['k_max']}, sigma_max = {r['sigma_max']}"
                                     + (f"\nfastest mode m = {r['fastest_mode']['m']} "
                                        f"(sigma = {r['fastest_mode']['sigma']:.6g})" if r["fastest_mode"] else "")
                                     + "".join(_scan_line(x) for x in ((r["tau_scan"] or {}).get("rows") or []))
                                     + f"\nwrote {r['png']}"
                                     + (f", {r['tau_scan']['png']}" if r["tau_scan"] else "")))
    return 0


def _scan_line(x: dict) -> str:
    rank = f", ranking m = {x['ranking']}" if "ranking" in x else ""
    return f"\ntau = {x['tau']:g}: k_c = {x['k_c']}, k_max = {x['k_max']}, sigma_max = {x['sigma_max']}{rank}"


def _tau(args):
    """The friction time of the run: --tau, its default for --model inertial, None for the friction model."""
    if args.model != "inertial":
        return None
    return TAU_DEFAULT if args.tau is None else float(args.tau)


def register(subparsers) -> None:
    p = subparsers.add_parser("dispersion", help="growth rates sigma(k) of lateral modes of the strip",
                              description=__doc__.split("\n\n")[1].replace("\n", " "),
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common(p)
    p.add_argument("--D", type=float, default=1.0, help="friction mobility D of the time-dependent model")
    p.add_argument("--model", choices=["friction", "inertial"], default="friction",
                   help="friction: momentum without inertia (fegran evolve's default); inertial: "
                        "eps (dj/dt + div(j v)) = -D grad p - j with eps = --tau (docs/evolve.md)")
    p.add_argument("--tau", type=float, default=None,
                   help=f"--model inertial: friction time eps = tau/t_0 (default {TAU_DEFAULT:g}, as fegran evolve)")
    p.add_argument("--tau-scan", default=None, metavar="T1,T2,..",
                   help="--model inertial: k_c, k_max, sigma_max (and with --delta the ranking of the modes) "
                        "at each friction time, beside the friction model; writes dispersion_tau.png")
    p.add_argument("--k-max", type=float, default=None, help="largest k of the curve (default 1.5 k_c, or 5)")
    p.add_argument("--nk", type=int, default=61, help="points of the k grid")
    p.add_argument("--delta", type=float, default=None, help="aspect ratio: list the modes m pi/Delta")
    p.add_argument("--m-max", type=int, default=None, help="with --delta: the largest m listed")
    p.add_argument("--cells", type=int, default=400, help="cells of the graded 1D mesh (P1, as fegran evolve's x)")
    p.add_argument("--beta", type=float, default=3.0, help="x-grading of the 1D mesh")
    p.add_argument("--out", default="results/dispersion", help="output directory (dispersion.json, dispersion.png)")
    p.set_defaults(func=cmd_dispersion)
