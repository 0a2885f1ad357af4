"""Branch switching at the m-th pitchfork (fegran.continuation.diagram) against the half (third) box.

Independent reference: the discrete problem on the box of height Delta with
``m k`` cell rows restricted to one of its ``m`` strips of height Delta/m is
the problem on the box of height Delta/m with ``k`` rows, and the states of
the small box continued evenly across its walls are states of the big one
(crossed diagonals: the mesh is mirror-symmetric about every row boundary).
So the m-th pitchfork of the big box is *exactly* m times the first
pitchfork of the small box, and the m = 2 branches of the big box at Delta
are the m = 1 states of the half box at Delta/2 -- found there by the Yc
amplitude (A3) of the first pitchfork, here by the lateral amplitude A_2.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_states import F, L, NX, NY_HALF, half_box_states, half_to_full  # noqa: F401 (a fixture)


def test_mth_pitchfork_is_m_times_first_of_the_small_box():
    from fegran.continuation.pitchforks import locate_pitchforks
    from fegran.steady.problem import SteadyProblem

    first = locate_pitchforks(SteadyProblem(L, F, 0.5, nx=NX, ny=NY_HALF), 1.0)[0].delta
    for m in (2, 3):
        pfs = locate_pitchforks(SteadyProblem(L, F, 0.5, nx=NX, ny=m * NY_HALF), m * 0.9, m_max=m)
        assert pfs[-1].m == m
        assert pfs[-1].delta == pytest.approx(m * first, rel=1e-8)


@pytest.mark.slow
def test_m2_branches_are_the_half_box_states(half_box_states):
    from fegran.continuation.diagram import bifurcation_diagram
    from fegran.continuation.pitchforks import lateral_amplitude
    from fegran.steady.problem import SteadyProblem

    p_half, zs = half_box_states
    p = SteadyProblem(L, F, 0.5, nx=NX, ny=2 * NY_HALF)
    d = bifurcation_diagram(p, 0.5, 2.0, m_max=2, locate_changes=False)
    assert [b.name for b in d.branches] == ["m1+", "m2+", "m2-"]
    assert d.mirrored == {"m1+": "m1-"}
    targets = [half_to_full(p_half, z, p) for z in zs[1:]]
    for br in d.branches[1:]:
        assert br.status == "reached delta_stop"
        z_end = br.end_state.z if br.end_state is not None else None
        assert z_end is not None
        err = min(np.max(np.abs(z_end - t)) / np.max(t) for t in targets)
        assert err < 1e-7, (br.name, err)
        # the two m = 2 branches are different states (walls vs middle), both with one unstable eigenvalue
        assert br.points[-1].n_unstable == 1
    a2 = sorted(b.points[-1].extra["A2"] for b in d.branches[1:])
    assert a2[0] < 0 < a2[1]


def test_stability_change_locator_finds_the_pitchfork_on_the_strip():
    """Regula falsi on the quasi-static eigenvalue where the strip's count of unstable modes changes (no fold)
    against the zero of the psi-metric eigenvalue of mode 1 (Brent): two pencils, one singular point."""
    from fegran.continuation.diagram import _Keeper, locate_stability_change
    from fegran.continuation.driver import DeltaContinuation
    from fegran.continuation.pitchforks import locate_pitchforks
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, F, 0.6, nx=NX, ny=NY_HALF)
    c = DeltaContinuation(p, max_delta_step=0.1)
    keep = _Keeper(c, 1)
    c.point_hooks.append(keep)
    strip, _ = c.strip_branch(0.6, 1.1)
    pts = strip.points
    i = next(k for k in range(len(pts) - 1) if pts[k].n_unstable == 0 and pts[k + 1].n_unstable == 1)
    ch = locate_stability_change(c, keep.states[id(pts[i])], keep.states[id(pts[i + 1])], 0,
                                 pts[i].sigma[0], pts[i + 1].sigma[0], xtol=1e-7)
    assert ch["kind"] == "real"
    d_psi = locate_pitchforks(SteadyProblem(L, F, 0.5, nx=NX, ny=NY_HALF), 1.0)[0].delta
    assert ch["delta"] == pytest.approx(d_psi, abs=1e-6)
