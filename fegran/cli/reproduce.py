"""``fegran reproduce``: the one-command reproduction report (see :mod:`fegran.reproduce`)."""
from __future__ import annotations

from pathlib import Path

from fegran.cli import emit


def cmd_reproduce(args) -> int:
    from fegran.reproduce import SETTINGS, STAGES, reproduce

    mode = "full" if args.full else "quick"
    if args.only:
        names = {s.name for s in STAGES}
        bad = [n for n in args.only if n not in names]
        if bad:
            from fegran.base.errors import ParameterError
            raise ParameterError("only", ",".join(bad), f"stage names from {sorted(names)}")
    from fegran.cli.guard import check_out_dir, lock_out

    check_out_dir("out", args.out)
    lock_out(args.out)                   # two reports into one folder at once are refused
    if mode == "full":
        import logging
        logging.getLogger("fegran").info(
            "full setting: %s; expect roughly 1-2 hours on 2 cores (Delta = 5 coarsening: ~25 min, "
            "2D continuation on 96x64: ~10 min per case) "
            "(completed stages are cached in %s/cache)", SETTINGS["full"], args.out)
    res = reproduce(Path(args.out), mode=mode, only=args.only, force=args.force)
    emit(args, {"report": res["report"], "mode": mode, "seconds": res["seconds"],
                "stages": {k: {"seconds": v.get("_seconds"), "cached": v.get("_cached")}
                           for k, v in res["stages"].items()}})
    return 0


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="regenerate the paper's figures and numbers; writes report.md")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="coarse meshes, short runs (default; minutes)")
    g.add_argument("--full", action="store_true", help="paper resolution (hours; says how long before it starts)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--only", nargs="+", default=None, help="run only these stages")
    p.add_argument("--force", action="store_true", help="ignore cached stages")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=cmd_reproduce)
