"""Inertial model in the science runs (issue 12): the steady test, SelectionStudy with the model, the stage."""
import json

import numpy as np
import pytest

from fegran.base.errors import ParameterError
from fegran.constitutive.relations import get_crs
from fegran.evolve import EvolveConfig, Evolution, Runner

CRS = get_crs("grossman")
L = CRS.convert_L(12500.0)


def test_inertial_start_is_not_called_steady():
    """A run starts with j = 0, so d nt/dt = -div j is ~0 for its first steps while j grows: the steady
    test must see the flux change too (the density test alone stopped this run after 3 steps, t = 5e-4)."""
    cfg = EvolveConfig(L=L, f=0.03, delta=2.0, nx=4, crs=CRS, model="inertial", tau=1000.0, dt_max=1e4)
    res = Runner(Evolution(cfg), out=None, progress=False).run(t_end=300.0, until_steady=True, steady_tol=1e-9)
    assert not res.steady and res.t_end == pytest.approx(300.0)


def test_inertial_steady_state_is_still_detected():
    """The other side of the steady test: a uniform closed elastic gas at rest is an exact steady state
    (v = 0, p constant) and is reported steady after the required 3 steps."""
    cfg = EvolveConfig(L=L, f=0.03, delta=1.0, nx=4, crs=CRS, model="inertial", tau=1000.0, closed=True,
                       init="uniform", noise=0.0)
    res = Runner(Evolution(cfg), out=None, progress=False).run(t_end=1e3, until_steady=True, steady_tol=1e-9)
    assert res.steady and res.steps == 3
