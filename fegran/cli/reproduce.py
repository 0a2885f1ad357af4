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
    import logging

    from fegran.reproduce.durations import announce

    log = logging.getLogger("fegran.reproduce")
    log.info("setting %s: %s (completed stages are cached in %s/cache)", mode, SETTINGS[mode], args.out)
    log.info("%s", announce(mode) or f"setting {mode}: no measured duration recorded yet "
                                     "(fegran/reproduce/durations.py)")
    res = reproduce(Path(args.out), mode=mode, only=args.only, force=args.force)
    emit(args, {"report": res["report"], "mode": mode, "seconds": res["seconds"],
                "stages": {k: {"seconds": v.get("_seconds"), "cached": v.get("_cached")}
                           for k, v in res["stages"].items()}})
    return 0


def _measured(mode: str) -> str:
    from fegran.reproduce.durations import MEASURED

    rec = MEASURED.get(mode)
    if rec is None:
        return "duration not measured yet"
    load = f" ({rec['load']})" if rec.get("load") else ""
    return f"measured {rec['seconds'] / 60:.1f} min on {rec.get('cpus', '?')} cores{load}, {rec.get('date', '?')}"


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="regenerate the paper's figures and numbers; writes report.md")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help=f"coarse meshes, short runs (default; {_measured('quick')})")
    g.add_argument("--full", action="store_true", help=f"finer meshes, longer runs ({_measured('full')}; "
                                                       "logged before it starts)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--only", nargs="+", default=None, help="run only these stages")
    p.add_argument("--force", action="store_true", help="ignore cached stages")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=cmd_reproduce)
