"""``fegran dispersion``: growth rates sigma(k) of lateral modes cos(k y) of the strip.

The time-dependent model of ``fegran evolve`` (``--model friction``, the default, or
``--model inertial --tau EPS``) linearised about its discrete strip on the graded 1D
mesh (:class:`fegran.evolve.dispersion.Dispersion`).  Prints ``k, sigma, sigma_imag`` on
a grid of ``k`` in ``[0, --k-max]``, the zero crossing ``k_c`` (null where the strip is
stable), ``k_max, sigma_max`` and, with ``--delta``, the admissible modes ``m pi/Delta``
with their rates and the fastest one; writes ``dispersion.png`` and ``dispersion.json``
into ``--out``.  ``--tau-scan T1,T2,..`` (inertial) adds ``k_c, k_max, sigma_max`` and the
ranking of the modes at each friction time beside the friction model
(:func:`fegran.evolve.dispersion.tau_scan`) and writes ``dispersion_tau.png``.  The step is
:func:`fegran.api.dispersion`.
"""
from __future__ import annotations

import argparse

from fegran.cli import add_common, emit, parameters


def parse_taus(text: str) -> list:
    """``"0.01,1,1e3"`` -> ``[0.01, 1.0, 1000.0]`` (each checked by :func:`fegran.api.dispersion`)."""
    from fegran.base.errors import ParameterError

    try:
        return [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise ParameterError("tau-scan", text, "a comma-separated list of 1 to 40 friction times in [1e-6, 1e8]") \
            from None


def cmd_dispersion(args) -> int:
    from fegran.api import dispersion
    from fegran.base.errors import ConvergenceError
    from fegran.cli.guard import check_out_dir, lock_out, remove_previous

    p = parameters(args, delta="delta")
    taus = None if args.tau_scan is None else parse_taus(args.tau_scan)
    check_out_dir("out", args.out)

    def before_writing():
        lock_out(args.out)
        # no file of an earlier run stays
        return remove_previous(args.out, ["dispersion.json", "dispersion.png", "dispersion_tau.png"])
    try:
        r = dispersion(p, model=args.model, tau=args.tau, D=args.D, k_max=args.k_max, nk=args.nk, m_max=args.m_max,
                       cells=args.cells, beta=args.beta, tau_scan=taus, out=args.out, before_writing=before_writing)
    except ConvergenceError as e:       # one JSON object with the failure and its history (exit 3)
        emit(args, e.result.as_dict(), human=lambda r: f"not converged: {r['error']}")
        return 3
    emit(args, r.as_dict(), human=lambda r: (f"k_c = {r['k_c']}, k_max = {r['k_max']}, sigma_max = {r['sigma_max']}"
                                             + (f"\nfastest mode m = {r['fastest_mode']['m']} "
                                                f"(sigma = {r['fastest_mode']['sigma']:.6g})" if r["fastest_mode"]
                                                else "")
                                             + "".join(_scan_line(x) for x in ((r["tau_scan"] or {}).get("rows") or []))
                                             + f"\nwrote {r['png']}"
                                             + (f", {r['tau_scan']['png']}" if r["tau_scan"] else "")))
    return 0


def _scan_line(x: dict) -> str:
    rank = f", ranking m = {x['ranking']}" if "ranking" in x else ""
    return f"\ntau = {x['tau']:g}: k_c = {x['k_c']}, k_max = {x['k_max']}, sigma_max = {x['sigma_max']}{rank}"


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
                   help="--model inertial: friction time eps = tau/t_0 (default 1000, as fegran evolve)")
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
