"""Every pitchfork of the strip (fegran.continuation.pitchforks): the 2D crossing of lateral mode m against m pi/k_c.

Independent reference: the 1D marginal-stability problem (F130)-(F150) of
:mod:`fegran.strip.stability` (its own P2 mesh and SLEPc solve) gives
``k_c`` and the prediction ``Delta_m = m pi/k_c`` (P1); the 2D crossings come
from the 2D pencil on the strip branch (bordered Newton matrix, lateral mode
identified by its projection on ``cos(m pi eta)``).  P1 must converge to it at
second order, and the Richardson extrapolation of two meshes must land on it
far closer than either mesh.
"""
from __future__ import annotations

import math

import pytest

L = 12500.0


@pytest.fixture(scope="module")
def two_meshes():
    from fegran.continuation.pitchforks import locate_pitchforks
    from fegran.steady.problem import SteadyProblem

    out = []
    for n in (16, 32):                       # ny = nx: the cell height per wavelength shrinks with m
        p = SteadyProblem(L, 0.030, 0.5, nx=n, ny=n)
        out.append(locate_pitchforks(p, 2.6))
    return out


def test_all_three_pitchforks_found_with_their_parity(two_meshes):
    for pfs in two_meshes:
        assert [pf.m for pf in pfs] == [1, 2, 3]
        assert [pf.parity for pf in pfs] == [-1, +1, -1]        # (-1)^m under y -> Delta - y
        for pf in pfs:
            assert pf.sigma_bracket[0] > 0.0 > pf.sigma_bracket[1]


def test_mth_pitchfork_converges_to_m_pi_over_kc(two_meshes):
    coarse, fine = two_meshes
    for a, b in zip(coarse, fine):
        assert a.delta_1d == pytest.approx(a.m * coarse[0].delta_1d, rel=1e-12)
        ea, eb = a.delta - a.delta_1d, b.delta - b.delta_1d
        order = math.log2(abs(ea / eb))
        assert 1.7 < order < 2.3, (a.m, ea, eb)
        richardson = b.delta + (b.delta - a.delta) / 3.0          # second order
        assert abs(richardson / b.delta_1d - 1.0) < 0.05 * abs(eb / b.delta_1d), (a.m, richardson, b.delta_1d)
