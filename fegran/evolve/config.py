"""The configuration of a time-dependent run (:class:`EvolveConfig`), validated before anything is built."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np

from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ParameterError, require_positive
from fegran.strip.shooting import check_f

PathLike = Union[str, Path]

#: the time-dependent models (fegran.evolve.forms)
MODELS = ("friction", "inertial")


@dataclass
class EvolveConfig:
    """Everything that defines a run's result (checked again on ``--resume``).

    ``L`` is the CR set's own scaled coefficient (``crs.convert_L(L_paper)``,
    which is :attr:`fegran.api.Parameters.L_crs`).
    """

    L: float
    f: float
    delta: float
    crs: CRSet = field(default_factory=get_crs)
    nx: int = 24                 #: cells in x (graded toward x = 0)
    ny: Optional[int] = None     #: cells in y; default ``ceil(nx * delta)``
    beta: float = 3.0            #: grading of the x-cells (mesh.grade)
    theta: float = 1.0           #: 1 = backward Euler, 0.5 = Crank-Nicolson
    D: float = 1.0               #: friction mobility (steady states do not depend on it)
    init: str = "strip"          #: "strip" (1/Z(x) of fegran.strip.shooting.shoot) or "uniform" (nt = f)
    noise: float = 1e-2          #: RMS relative amplitude of the initial noise (noise_field)
    #: instead of noise: the strip plus one lateral eigenmode cos(m pi y/Delta) (fegran.evolve.growth)
    init_mode: Optional[int] = None
    init_amplitude: float = 1e-3  #: its largest relative density perturbation max|dnt/nt|
    seed: int = 0                #: noise seed
    dt0: float = 1e-4            #: first time step
    dt_min: float = 1e-10
    dt_max: float = 1000.0
    rtol: float = 1e-3           #: local-error tolerance of the step control
    adaptive: bool = True        #: False: constant dt = dt0 (convergence studies)
    quad_degree: int = 4         #: quadrature degree of the flux terms
    newton_rtol: float = 1e-10    #: Newton: residual decrease, or
    newton_stol: float = 1e-9     #: ... a full Newton step below this (relative nt, p-share of log p)
    newton_loose_nt: float = 1e-6  #: after 6 iterations: accept a relative nt update below this ...
    newton_loose_p: float = 1e-4   #: ... and a p-share-weighted log p update below this
    nt_jam: float = 0.995        #: onset of the jamming pressure (close-packing safeguard)
    p_floor: float = 1e-3        #: thermal pressure floor of jammed cores, in units of 1/(L lam_strip)
    newton_max_it: int = 15
    #: "friction" (momentum without inertia, v = -D grad p/nt) or "inertial" (docs/evolve.md)
    model: str = "friction"
    #: inertial model: the friction time eps = tau/t_0 (the friction model is its limit tau -> 0 at fixed D)
    tau: float = 1000.0
    #: inertial model: upwind share of the momentum-advection flux (1: upwind, 0: central)
    upwind: float = 1.0
    #: no inelastic loss and no driving-wall heat flux: a closed elastic gas (verification)
    closed: bool = False

    def __post_init__(self):
        if self.ny is None:
            self.ny = max(2, int(math.ceil(self.nx * self.delta)))

    def validate(self) -> "EvolveConfig":
        """Raise :class:`~fegran.base.errors.ParameterError` for any parameter outside its range."""
        require_positive("L", self.L)
        require_positive("delta", self.delta)
        check_f(self.L, self.f, self.crs)
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 2):
                raise ParameterError(name, v, "an integer >= 2")
        if not (0.5 <= self.theta <= 1.0):
            raise ParameterError("theta", self.theta, "in [0.5, 1] (0.5: Crank-Nicolson, 1: backward Euler)")
        if self.init not in ("strip", "uniform"):
            raise ParameterError("init", self.init, "'strip' or 'uniform'")
        if self.init_mode is not None:
            if not (isinstance(self.init_mode, (int, np.integer)) and 1 <= self.init_mode <= self.ny // 2):
                raise ParameterError("init_mode", self.init_mode, f"an integer in [1, ny/2 = {self.ny // 2}]")
            if self.init != "strip":
                raise ParameterError("init", self.init, "'strip' with init_mode (a mode of the strip)")
        if not (0.0 < self.init_amplitude <= 0.1):
            raise ParameterError("init_amplitude", self.init_amplitude, "in (0, 0.1]")
        if not (0.0 <= self.noise < 0.5):
            raise ParameterError("noise", self.noise, "in [0, 0.5)")
        for name in ("D", "dt0", "dt_min", "dt_max", "rtol"):
            require_positive(name, getattr(self, name))
        if not (self.dt_min <= self.dt0 <= self.dt_max):
            raise ParameterError("dt0", self.dt0, f"in [dt_min, dt_max] = [{self.dt_min}, {self.dt_max}]")
        if not (0.0 <= self.p_floor < 0.1):
            raise ParameterError("p_floor", self.p_floor, "in [0, 0.1)")
        if not (0.9 <= self.nt_jam < 1.0):
            raise ParameterError("nt_jam", self.nt_jam, "in [0.9, 1)")
        if self.model not in MODELS:
            raise ParameterError("model", self.model, f"one of {', '.join(MODELS)}")
        if not (math.isfinite(self.tau) and 1e-6 <= self.tau <= 1e8):
            raise ParameterError("tau", self.tau, "in [1e-6, 1e8] (friction time, units of t_0)")
        if not (0.0 <= self.upwind <= 1.0):
            raise ParameterError("upwind", self.upwind, "in [0, 1] (1: upwind flux, 0: central)")
        if not (0.0 <= self.beta <= 10.0):
            raise ParameterError("beta", self.beta, "in [0, 10]")
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["crs"] = {"name": self.crs.name, "a": getattr(self.crs, "a", None)}
        return d

