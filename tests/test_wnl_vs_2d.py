r"""The weakly nonlinear bifurcation curve (MT420) of :mod:`fegran.wnl.coefficients` against the 2D branch of :mod:`fegran.continuation.driver`.

Two independent computations of the same branch near the pitchfork:

* MT420, ``|Y_c| = 2/(pi^2 B^{1/2}) |eps|^{1/2}`` with ``B`` from the 1D
  strip problem and its second-order corrections (:func:`fegran.wnl.coefficients.wnl_coefficients`,
  Chebyshev route; the initial-value route agrees with it to 1e-6 or better, ``test_wnl.py``);
  for ``B < 0`` the same relation holds with ``eps < 0`` (the branch bends back);
* the 2D finite-element branch of :class:`fegran.continuation.driver.DeltaContinuation`:
  pitchfork on the strip branch, then amplitude steps (fixed ``Y_c``, Delta the
  unknown: (A3) of ``fegran.continuation``, which gives ``Delta(Y_c)`` directly where
  Delta is a bad parameter), then pseudo-arclength.

``eps = Delta/Delta_bif - 1`` is measured from the *discrete* pitchfork
``Delta_bif`` of the same mesh, never from the 1D ``Delta_c = pi/k_c``: the mesh
error of the pitchfork is a constant shift of ``eps``, which dominates as
``eps -> 0``.  With P2 24x8 at f = 0.030 the pitchfork is 2.1e-5 (relative) above
``pi/k_c``; at the smallest ``eps`` used here (6.5e-5) measuring from ``pi/k_c``
would add a third to ``eps`` and take 13 % off the ratio, although the
coefficient of the square-root law itself is mesh-converged to ~1e-4 on that mesh
(the extrapolated ratio at ``eps -> 0`` converges to 1 under refinement, see
``test_mt420_limit_is_discretisation_error``).

Measured (P2 24x8, L = 12500; ``demos/benchmarks/bench_wnl_vs_2d.py`` prints the
tables, also on 48x16): ratio ``|Y_c|_2D/|Y_c|_MT420`` = 0.99997 at eps = 6.5e-5
and 0.9902 at eps = 0.021 for f = 0.030 (B = 2.67), 0.99982 at eps = 2e-5 for JR
f = 0.0378 (B = 0.81); at the small-B matched point f* = 0.023152 (B = 0.487) the
ratio leaves 1 % at eps = 1.4e-3 and 3 % at eps = 4.5e-3 (Delta - Delta_bif =
1.8e-3 and 5.8e-3); at the subcritical f = 0.034 (B = -1.04) the branch folds at
Delta = 1.09841, 0.43 % below Delta_bif = 1.10312.  The default-suite part runs
in ~15 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List

import numpy as np
import pytest

L_PAPER = 12500.0
F_SUPER = 0.030          #: Grossman, B = 2.67 (supercritical, large B)
F_STAR = 0.023152        #: Grossman matched point of docs/model.md: Delta_c(f*) = 1.28, B = 0.487
F_JR = 0.0378            #: the paper's f, Jenkins-Richman CRs at the same box (B = 0.81)
F_SUB = 0.034            #: Grossman, B = -1.04 (subcritical)
MESH = dict(nx=24, ny=8)  #: P2; pitchfork 2e-5 from pi/k_c, ~1-6 s per branch


# --------------------------------------------------------------------------- helpers
def mt420(w, eps: np.ndarray) -> np.ndarray:
    """|Y_c| of MT420 for the WNL result ``w``: ``2/(pi^2 |B|^{1/2}) |eps|^{1/2}`` where ``sign(eps) = sign(B)``, else NaN."""
    eps = np.asarray(eps, dtype=float)
    coef = w.yc_coefficient if w.B > 0 else 2.0 / (math.pi**2 * math.sqrt(-w.B))
    ok = np.sign(eps) == np.sign(w.B)
    return np.where(ok, coef * np.sqrt(np.abs(eps)), np.nan)


@dataclass
class Traced:
    """One + branch from the pitchfork with its MT420 comparison (arrays along the branch)."""

    wnl: object
    result: object                  #: ContinuationResult
    continuation: object            #: the DeltaContinuation (its problem holds the last state)
    eps: np.ndarray                 #: Delta/Delta_bif - 1 (discrete pitchfork of the same mesh)
    yc: np.ndarray
    ratio: np.ndarray               #: |Y_c|_2D / |Y_c|_MT420
    modes: List[str]

    @property
    def branch(self):
        return self.result.branches[0]

    @property
    def amplitude(self) -> np.ndarray:
        """Mask of the fixed-Y_c points (the small-amplitude part of the branch)."""
        return np.array([m == "amplitude" for m in self.modes])


def trace(f: float, crs_name: str = "grossman", *, yc_first: float = 0.001, amplitude_steps: int = 5,
          eps_stop: float = 0.02, max_delta_step: float = 0.002, nx: int = MESH["nx"], ny: int = MESH["ny"],
          eps_start: float = -0.005) -> Traced:
    """Strip from ``(1 + eps_start) Delta_c`` to ``(1 + eps_stop) Delta_c``, pitchfork, the + branch (P2)."""
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem
    from fegran.wnl.coefficients import wnl_coefficients

    crs = get_crs(crs_name)
    L = crs.convert_L(L_PAPER)
    w = wnl_coefficients(L, f, crs, method="chebyshev")
    # the amplitude steps must end below delta_stop: DeltaContinuation.trace would otherwise walk the
    # branch *away* from delta_stop (upward in Delta) for max_steps steps
    yc_last = yc_first * 2.0 ** (amplitude_steps - 1)
    if w.B > 0 and float(mt420(w, 1.0)) ** -2 * yc_last**2 > 0.8 * eps_stop:
        raise ValueError(f"eps_stop = {eps_stop} is below the eps of the last amplitude step (Y_c = {yc_last})")
    d0, d1 = (1.0 + eps_start) * w.delta_c, (1.0 + eps_stop) * w.delta_c
    p = SteadyProblem(L, f, d0, crs=crs, nx=nx, ny=ny, degree=2)
    c = DeltaContinuation(p, stability=None, yc_first=yc_first, amplitude_steps=amplitude_steps,
                          max_delta_step=max_delta_step)
    res = c.run(d0, d1, branches=(+1,))
    assert res.pitchfork is not None, "no pitchfork on the strip branch"
    br = res.branches[0]
    delta = br.column("delta")
    yc = br.column("Yc")
    # eps from the discrete pitchfork of this mesh, not from pi/k_c: their difference (2e-5 relative on
    # P2 24x8) is a constant offset of eps, comparable to eps itself at the smallest amplitudes (module doc)
    eps = delta / res.delta_bif - 1.0
    ratio = np.abs(yc) / mt420(w, eps)
    return Traced(w, res, c, eps, yc, ratio, [pt.mode for pt in br.points])


def leaves(eps: np.ndarray, ratio: np.ndarray, tol: float) -> float:
    """First ``eps`` (linear interpolation) at which ``|ratio - 1|`` exceeds ``tol``; NaN if it never does."""
    dev = np.abs(ratio - 1.0)
    out = np.flatnonzero(dev > tol)
    if out.size == 0:
        return float("nan")
    k = int(out[0])
    if k == 0:
        return float(eps[0])
    return float(np.interp(tol, [dev[k - 1], dev[k]], [eps[k - 1], eps[k]]))


def extrapolated_ratio(t: Traced) -> float:
    """The ratio at eps -> 0: linear extrapolation through the two smallest-eps points (deviation ~ eps)."""
    (e1, e2), (r1, r2) = t.eps[:2], t.ratio[:2]
    return float(r1 - (r2 - r1) / (e2 - e1) * e1)


def amplitude_solves(t: Traced, ycs) -> List[float]:
    """Delta at fixed Y_c (amplitude equation A3) from the pitchfork, secant predictor; one Newton each."""
    from fegran.continuation.records import State

    c, pf = t.continuation, t.result.pitchfork
    xs, ys, out = [pf.state], [0.0], []
    for yc in ycs:
        if len(xs) == 1:
            guess = pf.state + State(yc * pf.mode, 0.0, 0.0)       # mode normalised: dYc(mode) = 1
        else:
            guess = xs[-1] + ((yc - ys[-1]) / (ys[-1] - ys[-2])) * (xs[-1] - xs[-2])
        guess.z = np.maximum(guess.z, 1.0)
        c.set_state(guess)
        out.append(delta_at(t, yc))
        xs.append(c.get_state())
        ys.append(yc)
    return out


def delta_at(t: Traced, yc: float) -> float:
    """Delta at fixed Y_c (amplitude equation A3), Newton from the problem's current state."""
    from fegran.steady.scalars import amplitude_scalar
    from fegran.steady.solver import SteadySolver

    p = t.continuation.problem
    SteadySolver(p, extra_scalars=[amplitude_scalar(p, yc)]).solve("failed_amplitude_test")
    assert p.Yc() == pytest.approx(yc, rel=1e-9)
    return p.delta


# --------------------------------------------------------------------------- branches (module scope: traced once)
@pytest.fixture(scope="module")
def super030() -> Traced:
    """f = 0.030: Y_c = 0.001 ... 0.016 by amplitude steps (eps 6.5e-5 ... 0.017), arclength to eps = 0.021."""
    return trace(F_SUPER, eps_stop=0.021)


@pytest.fixture(scope="module")
def jr0378() -> Traced:
    """JR CRs at the paper's f = 0.0378 (same box): eps 2e-5 ... 8e-3."""
    return trace(F_JR, "jr", eps_stop=0.008)


@pytest.fixture(scope="module")
def star() -> Traced:
    """Matched f* (B = 0.487): amplitude steps to Y_c = 0.008 (eps 7.7e-4), then arclength in Delta steps of 6e-4."""
    return trace(F_STAR, amplitude_steps=4, eps_stop=0.012, max_delta_step=6e-4)


@pytest.fixture(scope="module")
def sub034() -> Traced:
    """f = 0.034 (B < 0): amplitude steps to Y_c = 0.008, arclength through the fold and back above Delta_bif."""
    return trace(F_SUB, amplitude_steps=4, eps_start=-0.01, eps_stop=0.02)


# --------------------------------------------------------------------------- (a) the limit eps -> 0
@pytest.mark.parametrize("name", ["super030", "jr0378"])
def test_ratio_tends_to_one_at_threshold(name, request):
    """Two supercritical points: |Y_c|_2D/|Y_c|_MT420 -> 1 as eps -> 0, within 1 % at the smallest eps."""
    t: Traced = request.getfixturevalue(name)
    w, br = t.wnl, t.branch
    assert w.B > 0 and w.bifurcation == "supercritical"
    # the pitchfork eps is measured from is the one of pi/k_c (mesh error 2e-5 here)
    assert abs(t.result.delta_bif / w.delta_c - 1.0) < 1e-3
    assert br.status == "reached delta_stop" and not br.folds
    assert np.all(t.eps > 0.0)                                   # supercritical: forward
    amp = t.amplitude
    assert amp.sum() == 5 and np.all(np.diff(t.eps[amp]) > 0)
    # smallest resolved eps: Delta - Delta_bif >= 2e-5, four decades above the pitchfork tolerance 1e-9
    assert t.eps[0] < 1e-4 and t.eps[0] * t.result.delta_bif > 1e-5
    assert abs(t.ratio[0] - 1.0) < 0.01, t.ratio[0]
    # ... and it tends to 1: the deviation shrinks monotonically toward threshold
    dev = np.abs(t.ratio[amp] - 1.0)
    assert np.all(np.diff(dev) > 0.0), dev


def test_mt420_limit_is_discretisation_error(star):
    """What is left of ratio - 1 at eps -> 0 is mesh error: it shrinks at least as h^2 from P2 12x4 to 24x8 (f*)."""
    coarse = trace(F_STAR, amplitude_steps=2, eps_stop=0.001, nx=12, ny=4)
    e_coarse = abs(extrapolated_ratio(coarse) - 1.0)
    e_fine = abs(extrapolated_ratio(star) - 1.0)
    assert e_fine < e_coarse / 4.0, (e_coarse, e_fine)            # measured 5.5e-3 -> 3.7e-4 (order ~4)
    print(f"\nf*: |ratio(eps -> 0) - 1| = {e_coarse:.2e} (P2 12x4), {e_fine:.2e} (P2 24x8)")


# --------------------------------------------------------------------------- (b) f = 0.030 up to eps = 0.02
def test_ratio_within_3_percent_up_to_eps_002_at_f030(super030):
    t = super030
    assert t.eps.max() >= 0.02
    assert np.all(np.isfinite(t.ratio))
    assert np.all(np.abs(t.ratio - 1.0) < 0.03), list(zip(t.eps, t.ratio))


# --------------------------------------------------------------------------- (c) small B: f*
def test_small_B_matched_point_holds_only_close_to_threshold(star, super030):
    """At f* (B = 0.487) MT420 has the same limit, but the quartic term takes over within eps ~ 1e-3.

    Asserted: the limit as in (a) (not loosened); the ratio leaves 1 % and
    then 3 % inside the traced range, and leaves 3 % before eps = 0.02 (the
    statement that holds at f = 0.030 fails at f*); at the eps where f* is 3 %
    off, the f = 0.030 branch is still within 1 %.
    """
    from fegran.wnl.coefficients import wnl_coefficients

    t = star
    w = t.wnl
    assert w.delta_c == pytest.approx(1.28, abs=1e-4)            # f* is the matched point
    assert 0.0 < w.B < wnl_coefficients(L_PAPER, F_SUPER, method="chebyshev").B
    assert t.branch.status == "reached delta_stop" and not t.branch.folds and np.all(t.eps > 0)
    assert abs(t.ratio[0] - 1.0) < 0.01, t.ratio[0]
    dev = np.abs(t.ratio - 1.0)
    assert np.all(np.diff(dev) > 0.0)                            # one crossing per level
    eps1, eps3 = leaves(t.eps, t.ratio, 0.01), leaves(t.eps, t.ratio, 0.03)
    assert math.isfinite(eps1) and math.isfinite(eps3) and t.eps[0] < eps1 < eps3
    assert eps3 < 0.02
    dev030_at_eps3 = float(np.interp(eps3, super030.eps, np.abs(super030.ratio - 1.0)))
    assert dev030_at_eps3 < 0.01, dev030_at_eps3
    print(f"\nf* = {F_STAR}: ratio leaves 1 % at eps = {eps1:.3e}, 3 % at eps = {eps3:.3e}; "
          f"f = 0.030 deviation there {dev030_at_eps3:.2e}")


# --------------------------------------------------------------------------- (d) subcritical: the fold
def test_subcritical_branch_bends_back_and_folds(sub034):
    """f = 0.034, B < 0: the branch leaves below Delta_bif along MT420 with eps < 0, folds, returns above."""
    t = sub034
    w, br, res = t.wnl, t.branch, t.result
    assert w.B < 0 and w.bifurcation == "subcritical" and w.yc_coefficient is None
    assert abs(res.delta_bif / w.delta_c - 1.0) < 1e-3
    # the bending back is the one B < 0 predicts: eps = (pi^4 B/4) Y_c^2 at small Y_c
    assert t.eps[0] < 0.0
    assert abs(t.ratio[0] - 1.0) < 0.01, t.ratio[0]
    amp = t.amplitude
    assert np.all(np.diff(np.abs(t.ratio[amp] - 1.0)) > 0.0)
    # continuation finds exactly one fold, a minimum of Delta below Delta_bif and below the 1D Delta_c
    assert br.status == "reached delta_stop"
    assert len(br.folds) == 1
    fold = br.folds[0]
    assert fold["kind"] == "minimum"
    assert fold["delta"] < res.delta_bif and fold["delta"] < w.delta_c
    i = next(k for k, pt in enumerate(br.points) if pt.fold)
    assert np.all(t.eps[:i] < 0.0)                               # the whole backward part is below Delta_bif
    assert all(pt.dDelta_ds < 0 for pt in br.points[:i]) and all(pt.dDelta_ds > 0 for pt in br.points[i:])
    assert t.eps[-1] > 0.0 and br.points[-1].delta == pytest.approx(1.02 * w.delta_c)   # back above


def test_subcritical_fold_location_by_fixed_yc(sub034):
    """The fold of the arclength continuation (vertex of Delta(s)) = the minimum of Delta(Y_c) at fixed Y_c.

    Independent parametrisation: Y_c is a good parameter through the fold, so
    the fold is ``min_Yc Delta(Y_c)`` (bounded Brent, amplitude equation A3 at
    every trial Y_c).  They agree to 1 % of the fold depth (measured 0.09 %),
    and the minimiser lies between the two points where dDelta/ds changed sign.
    """
    from scipy.optimize import minimize_scalar

    t = sub034
    fold = t.branch.folds[0]
    lo, hi = sorted(fold["Yc_bracket"])
    ycs = [0.001, 0.002, 0.004, 0.008, 0.012, 0.016, lo]
    deltas = amplitude_solves(t, ycs)
    assert np.all(np.diff(deltas) < 0.0)                         # still descending toward the fold
    # Brent from the last amplitude state (at Y_c = lo): every trial Newton starts next to the fold
    r = minimize_scalar(lambda y: delta_at(t, y), bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    d_fold = float(r.fun)
    depth = t.result.delta_bif - d_fold
    assert depth > 0.0
    assert lo < r.x < hi
    assert abs(fold["delta"] - d_fold) < 0.01 * depth, (fold["delta"], d_fold)
    print(f"\nf = 0.034: Delta_bif = {t.result.delta_bif:.7f}, fold {fold['delta']:.7f} (continuation), "
          f"{d_fold:.7f} at |Yc| = {r.x:.5f} (fixed Yc); difference {(fold['delta'] - d_fold) / depth:+.2%} of the depth")



# --------------------------------------------------------------------------- refinement (slow)
@pytest.mark.slow
def test_ratio_curve_converges_under_refinement():
    """f*: the ratio at the same Y_c (amplitude steps 0.001 ... 0.016, eps up to 3e-3) on P2 12x4, 24x8, 48x16.

    The change from 24x8 to 48x16 is at most a quarter of that from 12x4 to
    24x8 (at least second order; measured ~15x), so the eps where the ratio
    leaves 1 % and 3 % (test (c)) are properties of the problem, not of the mesh.
    """
    runs = [trace(F_STAR, amplitude_steps=5, eps_stop=0.005, nx=nx, ny=ny) for nx, ny in ((12, 4), (24, 8), (48, 16))]
    for t in runs:
        assert t.amplitude.sum() == 5
    r = [t.ratio[t.amplitude] for t in runs]
    yc = [t.yc[t.amplitude] for t in runs]
    assert np.allclose(yc[0], yc[1], rtol=1e-9) and np.allclose(yc[1], yc[2], rtol=1e-9)
    d1, d2 = float(np.max(np.abs(r[1] - r[0]))), float(np.max(np.abs(r[2] - r[1])))
    assert d2 < d1 / 4.0, (d1, d2)
    assert np.all(np.abs(r[2][:3] - 1.0) < 0.01)
    print(f"\nf*: max |ratio change| 12x4 -> 24x8: {d1:.2e}, 24x8 -> 48x16: {d2:.2e}")
