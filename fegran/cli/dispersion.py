"""``fegran dispersion``: growth rates sigma(k) of lateral modes cos(k y) of the strip.

The friction model of ``fegran evolve`` linearised about its discrete strip on
the graded 1D mesh (:class:`fegran.evolve.dispersion.Dispersion`).  Prints
``k, sigma, sigma_imag`` on a grid of ``k`` in ``[0, --k-max]``, the zero crossing
``k_c`` (null where the strip is stable), ``k_max, sigma_max`` and, with
``--delta``, the admissible modes ``m pi/Delta`` with their rates and the fastest
one; writes ``dispersion.png`` and ``dispersion.json`` into ``--out``.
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
    check_out_dir("out", args.out)
    return crs, L


def cmd_dispersion(args) -> int:
    crs, L = _check(args)
    import time

    import numpy as np

    from fegran.base.jsonutil import write_json_atomic
    from fegran.cli.guard import lock_out, remove_previous
    from fegran.evolve.dispersion import Dispersion

    t0 = time.perf_counter()
    out = Path(args.out)
    lock_out(out)
    remove_previous(out, ["dispersion.json", "dispersion.png"])
    d = Dispersion(L, args.f, crs, D=args.D, cells=args.cells, beta=args.beta)
    k_c = d.k_c()
    k_top = args.k_max if args.k_max is not None else (1.5 * k_c if k_c else 5.0)
    ks = np.linspace(0.0, k_top, args.nk)
    cv = d.curve(ks)
    k_m, s_m = d.k_max()
    res = {"L": float(args.L), "L_crs": L, "f": args.f, "crs": crs.name, "D": args.D, "cells": args.cells,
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
    res["wall_time"] = time.perf_counter() - t0
    res["json_file"] = str(out / "dispersion.json")
    write_json_atomic(out / "dispersion.json", res)
    emit(args, res, human=lambda r: (f"k_c = {r['k_c']}, k_max = {r['k_max']}, sigma_max = {r['sigma_max']}"
                                     + (f"\nfastest mode m = {r['fastest_mode']['m']} "
                                        f"(sigma = {r['fastest_mode']['sigma']:.6g})" if r["fastest_mode"] else "")
                                     + f"\nwrote {r['png']}"))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("dispersion", help="growth rates sigma(k) of lateral modes of the strip",
                              description=__doc__.split("\n\n")[1].replace("\n", " "),
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common(p)
    p.add_argument("--D", type=float, default=1.0, help="friction mobility D of the time-dependent model")
    p.add_argument("--k-max", type=float, default=None, help="largest k of the curve (default 1.5 k_c, or 5)")
    p.add_argument("--nk", type=int, default=61, help="points of the k grid")
    p.add_argument("--delta", type=float, default=None, help="aspect ratio: list the modes m pi/Delta")
    p.add_argument("--m-max", type=int, default=None, help="with --delta: the largest m listed")
    p.add_argument("--cells", type=int, default=400, help="cells of the graded 1D mesh (P1, as fegran evolve's x)")
    p.add_argument("--beta", type=float, default=3.0, help="x-grading of the 1D mesh")
    p.add_argument("--out", default="results/dispersion", help="output directory (dispersion.json, dispersion.png)")
    p.set_defaults(func=cmd_dispersion)
