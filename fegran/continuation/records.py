"""Records of a continuation run: the extended state ``x = (z, lam, Delta)``, branch points, branches, the pitchfork,
the result, and the clusters of a state (:mod:`fegran.base.clusters`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from fegran.base.clusters import PROMINENCE, column_density, count_clusters


# --------------------------------------------------------------------------- state vectors
@dataclass
class State:
    """A point ``x = (z, lam, Delta)`` of the extended space; ``z`` holds this rank's owned dofs."""

    z: np.ndarray
    lam: float
    delta: float

    def __add__(self, o: "State") -> "State":
        return State(self.z + o.z, self.lam + o.lam, self.delta + o.delta)

    def __sub__(self, o: "State") -> "State":
        return State(self.z - o.z, self.lam - o.lam, self.delta - o.delta)

    def __mul__(self, a: float) -> "State":
        return State(a * self.z, a * self.lam, a * self.delta)

    __rmul__ = __mul__

    def copy(self) -> "State":
        return State(self.z.copy(), self.lam, self.delta)


# --------------------------------------------------------------------------- records
@dataclass
class BranchPoint:
    """One converged point of a branch, with its functionals and stability."""

    branch: str                     #: "strip", "+" or "-"
    sign: int                       #: 0 on the strip, +1/-1 for the mirror branches
    delta: float
    Yc: float
    lam: float
    z_min: float
    z_max: float
    close_packed_area: float
    close_packed_dofs: int
    mass_error: float
    s: float                        #: arclength (A2 norm) from the start of the branch
    dDelta_ds: float                #: tangent component; its sign change marks a fold
    snes_iterations: int
    mode: str                       #: "natural", "amplitude" or "arclength"
    clusters: int = 0               #: number of clusters (:mod:`fegran.base.clusters`; 1 for the strip)
    y_peak: float = float("nan")    #: y (from the bottom wall) of the highest cluster (NaN: the strip)
    fold: bool = False
    stable: Optional[bool] = None   #: quasi-static growth rates all decaying (stability2d)
    n_unstable: Optional[int] = None
    sigma: List[float] = field(default_factory=list)        #: smallest Re(sigma) (stability2d)
    sigma_imag: List[float] = field(default_factory=list)
    extra: dict = field(default_factory=dict)   #: functionals added by DeltaContinuation.point_hooks

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Branch:
    """A traced branch: its points, the folds passed and how tracing ended."""

    name: str
    sign: int
    points: List[BranchPoint] = field(default_factory=list)
    folds: List[dict] = field(default_factory=list)
    status: str = "running"
    seconds: float = 0.0
    end_state: Optional[State] = field(default=None, repr=False)

    def column(self, key: str) -> np.ndarray:
        return np.array([getattr(p, key) for p in self.points], dtype=float)

    def as_dict(self) -> dict:
        return {"name": self.name, "sign": self.sign, "status": self.status, "folds": self.folds,
                "seconds": self.seconds, "points": [p.as_dict() for p in self.points]}


@dataclass
class Pitchfork:
    """The symmetry-breaking bifurcation on the strip branch."""

    delta: float                    #: delta_bif
    lam: float
    state: State = field(repr=False)
    mode: np.ndarray = field(repr=False)   #: critical odd eigenvector (owned z-part), dYc(mode) = 1
    sigma_bracket: Tuple[float, float] = (float("nan"), float("nan"))
    evaluations: int = 0

    def as_dict(self) -> dict:
        return {"delta_bif": self.delta, "lam": self.lam, "sigma_bracket": list(self.sigma_bracket),
                "evaluations": self.evaluations}


@dataclass
class ContinuationResult:
    strip: Branch
    pitchfork: Optional[Pitchfork]
    branches: List[Branch]
    seconds: float = 0.0

    @property
    def delta_bif(self) -> Optional[float]:
        return None if self.pitchfork is None else self.pitchfork.delta

    def all_points(self) -> List[BranchPoint]:
        pts = list(self.strip.points)
        for b in self.branches:
            pts.extend(b.points)
        return pts


def wall_clusters(problem, prominence: float = PROMINENCE) -> Tuple[int, float]:
    """Clusters of the state (:mod:`fegran.base.clusters`: maxima of the column density ``rho = ∫ n dx``) and
    the y (from the bottom wall) where ``rho`` is largest: the highest cluster, or, on a weakly broken
    strip, the wall it leans to (NaN for the laterally uniform strip).  Collective.
    """
    V = problem.V
    n_own = V.dofmap.index_map.size_local
    xy = V.tabulate_dof_coordinates()[:n_own, :2]
    gather = lambda a: np.concatenate(problem.comm.allgather(a))  # noqa: E731
    x, eta, dens = gather(xy[:, 0]), gather(xy[:, 1]), gather(1.0 / problem.z.x.array[:n_own])
    y, rho = column_density(x, eta * problem.delta, dens)
    count, peaks = count_clusters(rho, prominence)
    if peaks.size:
        return count, float(y[peaks[np.argmax(rho[peaks])]])
    if float(rho.max() - rho.min()) <= 1e-9 * float(rho.max()):     # laterally uniform: the strip
        return count, float("nan")
    return count, float(y[np.argmax(rho)])
