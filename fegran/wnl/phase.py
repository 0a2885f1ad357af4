r"""The (L, f) phase diagram of the strip state (issue 11, section 4; ``docs/phase.md``).

At each ``L`` of a log grid (the paper's ``L``; ``crs.convert_L`` gives the
set's own coefficient, as everywhere in fegran) the area fractions
``0 < f < 1`` fall into four regions:

* **infeasible**: ``f >= f_max(L)`` (no strip state, :func:`fegran.strip.shooting.f_max`);
* **stable strip**: ``sigma_min(f) >= 0`` of (F130)-(F150), i.e. outside the
  instability interval ``(f1, f2)`` (:func:`fegran.strip.stability.instability_interval`);
* **supercritical / subcritical pitchfork**: inside ``(f1, f2)``, by the sign of
  the Landau coefficient ``B`` of (MT420) (:func:`fegran.wnl.coefficients.B_curve`,
  whose zeros are located by Brent's method between sign changes of ``nf``
  samples, the same definition as ``fegran wnl-curve`` and the ``wnl`` stage).

The contours ``Delta_c(f) = level`` are the roots of
``sigma_min(f) = -(pi/level)^2`` found by :func:`fegran.strip.stability.delta_c_crossings`
(fegran's one f* finder) on each monotone side of the sampled curve; at one
``L`` a level gives the interval ``[f_lo, f_hi]`` where ``Delta_c < level``.
So every boundary of the diagram is a root found at its own ``L``, not a
grid reading; the ``f`` samples only bracket the roots.

Methods (measured cost of one ``(L, f)`` point on this machine, ``docs/phase.md``):
the interval by FE + SLEPc (robust up to ``f_max`` at every ``L``; the
Chebyshev strip Newton fails close to ``f_max`` at ``L >= 1e5``), ``B`` and the
``Delta_c`` roots by Chebyshev collocation (route (b), the cheapest; route (a)
``"ivp"`` is the independent check in ``tests/test_phase.py``).  All the strip
states of one ``L`` come from one :class:`~fegran.strip.sweep.StripSweep`: each
is continued in ``f`` from the ones solved before at that ``L`` (a few ODE
integrations instead of a shooting search from scratch; ``strip_start="scratch"``
is the route from scratch, the check).

Parallel and resumable (:func:`compute_diagram`): the points (one per ``L``)
are taken by the ranks of a communicator as they become free, each rank computes its share
serially (only ``COMM_SELF`` solvers), writes one JSON record per point as
soon as it is done (``OUT/cache/phase/<key>.json``, atomic, ``key`` a hash of
every setting the record depends on), and rank 0 gathers.  A rerun reuses the
records whose key matches; a changed setting changes the key.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from fegran.base.errors import ParameterError
from fegran.base.jsonutil import jsonable, write_json_atomic
from fegran.constitutive.relations import A_GROSSMAN, CRSet, get_crs
from fegran.strip.shooting import f_max
from fegran.strip.stability import MarginalCurve, delta_c_crossings, instability_interval
from fegran.strip.sweep import StripSweep
from fegran.wnl.coefficients import B_curve

log = logging.getLogger("fegran.wnl")

#: the paper's showcase point and its Delta_c (docs/model.md); f* is where fegran's Delta_c(f*) = 1.28
L_PAPER, F_PAPER, DELTA_C_PAPER = 1.25e4, 0.0378, 1.28
#: default Delta_c contour levels: the paper's 1.28 and the boxes of issue 11 section 2
LEVELS = (1.28, 2.0, 3.0, 5.0, 8.0)
#: the collocation sigma of each WNL route, so contours and B use the same discretisation
_SIGMA_OF_WNL = {"chebyshev": "chebyshev", "ivp": "shooting"}
#: bump when the content of a point record changes (invalidates old caches)
FORMAT = 1
REGIONS = ("infeasible", "stable", "supercritical", "subcritical")
STRIP_STARTS = ("continued", "scratch")


@dataclass(frozen=True)
class PhaseSettings:
    """Everything a diagram depends on (the cache key of each point is made from it)."""

    crs: str = "grossman"
    a: float = A_GROSSMAN
    L_min: float = 1e2
    L_max: float = 1e6
    nL: int = 30
    nf: int = 24                          #: f samples: the interval scan of (0, f_max) and the B samples in (f1, f2)
    levels: Tuple[float, ...] = LEVELS
    sigma_method: str = "fe"              #: the instability interval
    wnl_method: str = "chebyshev"         #: B and the Delta_c roots
    #: the strip states at one L: "continued" in f from the ones solved before there
    #: (:class:`fegran.strip.sweep.StripSweep`), or each from "scratch" (the check)
    strip_start: str = "continued"

    def __post_init__(self):
        check = [("L-min", self.L_min, self.L_min > 0 and math.isfinite(self.L_min), "> 0 (finite)"),
                 ("L-max", self.L_max, math.isfinite(self.L_max) and self.L_min <= self.L_max <= 1e9,
                  f"in [L-min = {self.L_min:g}, 1e9]"),
                 ("nL", self.nL, isinstance(self.nL, int) and 1 <= self.nL <= 2000, "an integer in [1, 2000]"),
                 ("nL", self.nL, self.nL >= 2 or self.L_min == self.L_max, ">= 2 when L-min < L-max"),
                 ("nf", self.nf, isinstance(self.nf, int) and 8 <= self.nf <= 400, "an integer in [8, 400]"),
                 ("sigma-method", self.sigma_method, self.sigma_method in ("fe", "chebyshev", "shooting"),
                  "'fe', 'chebyshev' or 'shooting'"),
                 ("wnl-method", self.wnl_method, self.wnl_method in _SIGMA_OF_WNL, "'chebyshev' or 'ivp'"),
                 ("strip-start", self.strip_start, self.strip_start in STRIP_STARTS, "'continued' or 'scratch'")]
        for name, value, ok, allowed in check:
            if not ok:
                raise ParameterError(name, value, allowed)
        if not self.levels or not all(math.isfinite(x) and x > 0 for x in self.levels):
            raise ParameterError("delta-c", list(self.levels), "a non-empty list of positive numbers")
        object.__setattr__(self, "levels", tuple(sorted(set(float(x) for x in self.levels))))

    def crs_set(self) -> CRSet:
        return get_crs(self.crs, self.a) if self.crs == "grossman" else get_crs(self.crs)

    def L_values(self) -> np.ndarray:
        """The paper's L on a log grid, both ends included exactly."""
        if self.nL == 1:
            return np.array([float(self.L_min)])
        Ls = np.geomspace(self.L_min, self.L_max, self.nL)
        Ls[0], Ls[-1] = self.L_min, self.L_max
        return Ls

    def point_key(self, L_paper: float) -> str:
        """The cache key of the record at ``L_paper``: a hash of what that record depends on."""
        dep = {"format": FORMAT, "crs": self.crs, "a": repr(float(self.a)), "L": repr(float(L_paper)),
               "nf": self.nf, "levels": [repr(x) for x in self.levels], "sigma_method": self.sigma_method,
               "wnl_method": self.wnl_method, "strip_start": self.strip_start}
        return hashlib.sha256(json.dumps(dep, sort_keys=True).encode()).hexdigest()[:16]


def phase_point(L_paper: float, s: PhaseSettings) -> dict:
    """The regions and ``Delta_c`` contours at one ``L`` (the paper's); a JSON-able record.

    Keys: ``L`` (paper's), ``L_scaled``, ``f_max``, ``f1``, ``f2`` (null where
    the strip is stable at every f), ``supercritical``, ``subcritical``
    (lists of ``[f_lo, f_hi]``), ``B_zeros``, ``delta_c_min`` and its
    ``f_delta_c_min`` (the smallest sampled ``Delta_c``), ``delta_c``
    (``{level: [f_lo, f_hi] | null}``), ``seconds``.
    """
    t0 = time.perf_counter()
    crs = s.crs_set()
    L = crs.convert_L(float(L_paper))
    fm = f_max(L, crs)
    rec = {"L": float(L_paper), "L_scaled": float(L), "f_max": fm, "f1": None, "f2": None,
           "supercritical": [], "subcritical": [], "B_zeros": [], "delta_c_min": None, "f_delta_c_min": None,
           "delta_c": {f"{x:g}": None for x in s.levels}}
    # one sweep for the interval scan, the B samples and the Delta_c roots: every strip state
    # is continued from the ones solved before at this L
    sweep = StripSweep(L, crs) if s.strip_start == "continued" else None
    iv = instability_interval(L, crs, n_scan=s.nf, method=s.sigma_method, sweep=sweep)
    if iv is not None:
        cur = B_curve(L, crs, n=s.nf, method=s.wnl_method, interval=iv, sweep=sweep)
        sm = -(math.pi / cur.delta_c) ** 2
        mc = MarginalCurve(L=L, crs=crs, f1=iv[0], f2=iv[1], f=cur.f, delta_c=cur.delta_c, sigma_min=sm, f_max=fm)
        i = int(np.argmin(cur.delta_c))
        rec.update(f1=iv[0], f2=iv[1], supercritical=[list(t) for t in cur.supercritical],
                   subcritical=[list(t) for t in cur.subcritical], B_zeros=list(cur.zeros),
                   delta_c_min=float(cur.delta_c[i]), f_delta_c_min=float(cur.f[i]))
        for x in s.levels:
            roots = delta_c_crossings(L, x, crs, curve=mc, method=_SIGMA_OF_WNL[s.wnl_method], sweep=sweep)
            if len(roots) == 2:
                rec["delta_c"][f"{x:g}"] = roots
            elif roots:             # the level is crossed on one side only within the samples
                log.warning("Delta_c = %g at L = %g: one crossing only (%s)", x, L_paper, roots)
    rec["seconds"] = time.perf_counter() - t0
    return jsonable(rec)


def boundaries(rec: dict) -> Dict[str, Optional[float]]:
    """Every boundary of a point record by name: ``f_max``, ``f1``, ``f2``, the ``B`` zeros, the ends of
    the super- and subcritical intervals and the ``Delta_c`` roots (to compare two records)."""
    out = {"f_max": rec["f_max"], "f1": rec["f1"], "f2": rec["f2"]}
    out.update({f"B zero {i}": z for i, z in enumerate(rec["B_zeros"])})
    for kind in ("supercritical", "subcritical"):
        out.update({f"{kind} {i}{end}": x for i, iv in enumerate(rec[kind]) for end, x in zip("ab", iv)})
    for lvl, roots in rec["delta_c"].items():
        out.update({f"Delta_c = {lvl} root {i}": x for i, x in enumerate(roots or [])})
    return out


def region(rec: dict, f: float) -> str:
    """The region of ``f`` at the record's ``L``: one of ``REGIONS``."""
    if f >= rec["f_max"]:
        return "infeasible"
    if rec["f1"] is None or not (rec["f1"] < f < rec["f2"]):
        return "stable"
    if any(a <= f <= b for a, b in rec["supercritical"]):
        return "supercritical"
    return "subcritical"


class _Counter:
    """A shared counter of work items: ``next()`` returns ``0, 1, 2, ...`` across all ranks, each value once.

    Dynamic load balancing (the cost of a point varies ~25x over the L range): every rank takes the next
    point when it is free.  An atomic ``Fetch_and_op`` on a one-integer RMA window on rank 0 (passive
    target: rank 0 need not be in an MPI call, it computes points too); serial: a plain count.
    """

    def __init__(self, comm):
        self.comm, self.i, self.win = comm, 0, None
        if comm.size > 1:
            from mpi4py import MPI

            self.win = MPI.Win.Allocate(8 if comm.rank == 0 else 0, 8, comm=comm)
            if comm.rank == 0:
                self.win.Lock(0, MPI.LOCK_EXCLUSIVE)
                self.win.Put(np.zeros(1, dtype="i8"), 0)
                self.win.Unlock(0)
            comm.Barrier()

    def next(self) -> int:
        if self.win is None:
            self.i += 1
            return self.i - 1
        from mpi4py import MPI

        one, got = np.ones(1, dtype="i8"), np.zeros(1, dtype="i8")
        self.win.Lock(0, MPI.LOCK_SHARED)
        self.win.Fetch_and_op(one, got, 0, 0, MPI.SUM)
        self.win.Unlock(0)
        return int(got[0])

    def free(self) -> None:
        if self.win is not None:
            self.comm.Barrier()         # nobody still reads the counter
            self.win.Free()
            self.win = None


def _read(path: Path, key: str) -> Optional[dict]:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return d if isinstance(d, dict) and d.get("key") == key else None


@dataclass
class Diagram:
    """The computed diagram: settings, one record per L, contours, marked points."""

    settings: PhaseSettings
    points: List[dict]
    marked: dict
    seconds: float
    ranks: int
    cached: int                             #: records reused from the cache
    delta_c_contours: Dict[str, List[List[float]]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["settings"]["levels"] = list(self.settings.levels)
        return jsonable(d)


def compute_diagram(s: PhaseSettings, cache_dir: Optional[Path] = None, comm=None) -> Optional[Diagram]:
    """The diagram of ``s``; the points split over ``comm`` (default ``MPI.COMM_WORLD``); rank 0 returns it.

    ``cache_dir``: one record per point, reused when its key matches (resume).
    The other ranks return ``None``.  The points are taken largest ``L`` first
    (the cost grows with ``L``) by whichever rank is free (``_Counter``).
    """
    from mpi4py import MPI

    comm = comm or MPI.COMM_WORLD
    t0 = time.perf_counter()
    Ls = list(s.L_values())
    marked_L = L_PAPER
    if not any(abs(x - marked_L) <= 1e-12 * marked_L for x in Ls):
        Ls.append(marked_L)                  # the paper's L, for the marked points (not a grid point)
    Ls = sorted(Ls)
    keys = [s.point_key(x) for x in Ls]
    recs: List[Optional[dict]] = [None] * len(Ls)
    if cache_dir is not None and comm.rank == 0:
        for i, k in enumerate(keys):
            recs[i] = _read(Path(cache_dir) / f"{k}.json", k)
    recs = comm.bcast(recs, root=0)
    pending = [i for i, r in enumerate(recs) if r is None]
    n_cached = len(Ls) - len(pending)
    if n_cached:
        log.info("phase diagram: %d of %d points from the cache %s", n_cached, len(Ls), cache_dir)
    # the most expensive points (largest L) first, each taken by the next free rank (longest-first
    # dynamic scheduling); every point is computed on COMM_SELF, so the result does not depend on who
    pending.sort(key=lambda i: -Ls[i])
    counter = _Counter(comm)
    done = {}
    while True:
        j = counter.next()
        if j >= len(pending):
            break
        i = pending[j]
        r = phase_point(Ls[i], s)
        r["key"] = keys[i]
        if cache_dir is not None:
            write_json_atomic(Path(cache_dir) / f"{keys[i]}.json", r)
        done[i] = r
        log.info("phase diagram (%s): L = %.4g done in %.1f s (rank %d; %d of %d points taken, %.0f s)", s.crs,
                 Ls[i], r["seconds"], comm.rank, min(j + 1, len(pending)), len(pending), time.perf_counter() - t0)
    counter.free()
    gathered = comm.gather(done, root=0)
    if comm.rank != 0:
        return None
    for g in gathered:
        for i, r in g.items():
            recs[i] = r
    grid = set(float(x) for x in s.L_values())
    points = [r for r in recs if r["L"] in grid]
    paper = next(r for r in recs if abs(r["L"] - marked_L) <= 1e-12 * marked_L)
    f_star = paper["delta_c"].get(f"{DELTA_C_PAPER:g}") or []
    marked = {"paper": {"L": L_PAPER, "f": F_PAPER, "region": region(paper, F_PAPER)},
              "f_star": [{"L": L_PAPER, "f": x, "region": region(paper, x)} for x in f_star],
              "record_at_paper_L": paper}
    contours = {f"{x:g}": [[p["L"], *p["delta_c"][f"{x:g}"]] for p in points if p["delta_c"][f"{x:g}"]]
                for x in s.levels}
    return Diagram(settings=s, points=points, marked=marked, seconds=time.perf_counter() - t0, ranks=comm.size,
                   cached=n_cached, delta_c_contours=contours)


__all__ = ["PhaseSettings", "Diagram", "phase_point", "compute_diagram", "region", "boundaries", "REGIONS",
           "LEVELS", "STRIP_STARTS"]
