"""The inertial model (``EvolveConfig(model="inertial")``): verification against independent numbers.

(a) a sound wave in a closed uniform gas against the analytic dispersion relation
(a cubic in sigma derived here in primitive variables, not from the model's forms);
(b) tau -> 0 against the friction model's trajectory (another set of forms);
the upwind share of the momentum-advection flux; (d) relaxation to the steady
solver's broken state; (e) serial against ``mpirun -n 2``, checkpoint/resume
against an unbroken run, theta = 1/2 and 1, mass, and the steady state at rest.
"""
import json
import math
import shutil
import subprocess

import numpy as np
import pytest

from conftest import serial_and_two_ranks
import ufl
import dolfinx.fem
from mpi4py import MPI

from fegran.constitutive.relations import get_crs
from fegran.evolve import EvolveConfig, Evolution, Runner

L_PAPER = 12500.0
CRS = get_crs("grossman")


# --------------------------------------------------------------------------- (a) sound wave
def sound_cubic(eps: float, D: float, nt0: float, T0: float, k: float, crs=CRS):
    r"""Roots of the linear dispersion relation of a closed uniform gas at rest, and the sound eigenvector.

    Linearise about ``(nt0, T0, v = 0)`` (no loss, no driving): continuity
    ``d nt/dt + nt0 div v = 0``, momentum ``eps nt0 dv/dt = -D grad p - nt0 v``, temperature
    ``nt0 dT/dt = -p0 div v + kappa lap T`` with ``p = T/t(z)``, ``z = 1/nt``, so
    ``dp = a dT + b dnt``, ``a = 1/t(z0)``, ``b = T0 t'(z0) z0^2/t(z0)^2``, and the conductivity
    ``kappa = K(z0) T0^{1/2}``, ``K = F/(t^{1/2} t')``.  The standing mode ``nt = N cos(kx)``,
    ``T = Theta cos(kx)``, ``j = nt0 v = (Jx sin(kx), 0)`` gives ``sigma N + k Jx = 0``,
    ``(eps sigma + 1) Jx = D k (a Theta + b N)``, ``(nt0 sigma + kappa k^2) Theta = p0 sigma N/nt0``:

    .. math::  (\epsilon\sigma + 1)\,\sigma\,(nt_0\sigma + \kappa k^2)
               + D k^2\,[a p_0 \sigma/nt_0 + b\,(nt_0\sigma + \kappa k^2)] = 0 .

    Returns ``(roots, sigma_sound, (N, Theta, Jx), no_conduction)``: the sound root with
    ``Im > 0``, its eigenvector (``N = 1``) and the sound root of the same cubic at ``kappa = 0``.
    """
    z0 = 1.0 / nt0
    d = crs.derivatives(z0, 1)
    t0, tz, F0 = d["t"], d["t_z1"], d["F"]
    p0 = T0 / t0
    a, b = 1.0 / t0, T0 * tz * z0**2 / t0**2
    kap = F0 / (math.sqrt(t0) * tz) * math.sqrt(T0)
    k2 = k * k
    roots = np.roots([eps * nt0, eps * kap * k2 + nt0, kap * k2 + D * k2 * (a * p0 / nt0 + b * nt0),
                      D * k2 * b * kap * k2])
    s = roots[np.argmax(roots.imag)]
    vec = (1.0, p0 * s / (nt0 * (nt0 * s + kap * k2)), -s / k)
    r0 = np.roots([eps * nt0, nt0, D * k2 * (a * p0 / nt0 + b * nt0)])
    return roots, s, vec, r0[np.argmax(r0.imag)]


def prony(a: np.ndarray, dt: float) -> complex:
    """Multiplier ``mu`` (Im >= 0) of the two-term linear recurrence ``a[n+1] = c1 a[n] + c2 a[n-1]``
    fitted by least squares to the equally spaced samples ``a`` (a damped oscillation ``Re(C mu^n)``)."""
    M = np.column_stack([a[1:-1], a[:-2]])
    c1, c2 = np.linalg.lstsq(M, a[2:], rcond=None)[0]
    mu = np.roots([1.0, -c1, -c2]).astype(complex)
    return complex(mu[np.argmax(mu.imag)])


#: the sound-wave case: weakly damped (Q = |Im/Re| = 15), heat conduction 57 % of the damping
SOUND = dict(eps=10.0, D=1.0, nt0=0.3, T0=1.0)


def sound_run(nx: int, dt: float, periods: float = 4.0, amplitude: float = 1e-4, skip: int = 5):
    """A closed-gas run (Crank-Nicolson, fixed dt) started on the real part of the sound eigenvector.

    Returns ``(sigma_exact, mu, dt, mass_drift, seconds)``: ``mu`` the Prony multiplier of
    ``A(t) = ∫ nt cos(pi x)`` (after ``skip`` steps, where the slight mismatch of the start with
    the discrete eigenvector has excited the fast heat mode)."""
    import time

    k = math.pi
    _, s, (N, Th, Jx), _ = sound_cubic(k=k, **SOUND)
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=0.25, nx=nx, ny=2, beta=0.0, model="inertial", closed=True,
                       tau=SOUND["eps"], D=SOUND["D"], adaptive=False, theta=0.5, dt0=dt)
    evo = Evolution(cfg, MPI.COMM_SELF)
    A = amplitude * SOUND["nt0"]
    evo.set_state(lambda x: SOUND["nt0"] + A * N * np.cos(k * x[0]),
                  lambda x: SOUND["T0"] + A * Th.real * np.cos(k * x[0]),
                  lambda x: np.vstack([A * Jx.real * np.sin(k * x[0]), 0.0 * x[0]]))
    X = ufl.SpatialCoordinate(evo.msh)
    amp = dolfinx.fem.form(ufl.split(evo.u)[0] * ufl.cos(k * X[0]) * ufl.dx(metadata={"quadrature_degree": 6}))
    m0 = evo.mass()
    t0 = time.perf_counter()
    samples = [dolfinx.fem.assemble_scalar(amp)]
    for _ in range(int(round(periods * 2 * math.pi / s.imag / dt))):
        assert evo.step(dt).converged
        evo.accept()
        samples.append(dolfinx.fem.assemble_scalar(amp))
    return s, prony(np.array(samples[skip:]), dt), abs(evo.mass() - m0) / m0, time.perf_counter() - t0


def semi_discrete(mu: complex, dt: float) -> complex:
    """The eigenvalue ``lam`` of the space-discrete system whose Crank-Nicolson multiplier is
    ``mu = (1 + lam dt/2)/(1 - lam dt/2)``: the rate without the time error."""
    return 2.0 / dt * (mu - 1.0) / (mu + 1.0)


def test_sound_cubic_limits():
    """The cubic's roots: without conduction the sound root is that of ``eps s^2 + s + D k^2 c_T^2`` (adiabatic),
    with it the heat root is real and negative; and the case is weakly damped with a visible conduction share."""
    roots, s, _, s_ad = sound_cubic(k=math.pi, **SOUND)
    heat = roots[np.argmin(np.abs(roots.imag))]
    assert heat.imag == 0.0 and heat.real < -10 * abs(s.real)
    assert s_ad.real == pytest.approx(-1.0 / (2 * SOUND["eps"]), rel=1e-12)      # friction alone: -1/(2 eps)
    assert abs(s.imag / s.real) > 10                                              # weakly damped
    share = (s.real - s_ad.real) / s.real                                         # conduction's share: 0.57
    assert 0.3 < share < 0.8
    # conduction makes the wave nearly isothermal: slower than adiabatic sound
    assert s.imag < 0.8 * s_ad.imag


def test_sound_wave_damping_and_frequency():
    """(a) Rate and frequency of the sound wave against the cubic, to 1 % (measured: 0.19 %, 0.09 % at nx = 32,
    dt = 0.05); the space error alone (the Cayley inverse of the Prony multiplier removes the Crank-Nicolson
    error exactly for a linear system) falls with the mesh at about second order (measured ratio 3.4)."""
    errs = {}
    for nx in (16, 32):
        s, mu, drift, _ = sound_run(nx, 0.05)
        assert drift < 1e-13
        lam = semi_discrete(mu, 0.05)
        errs[nx] = abs(lam / s - 1.0)
        if nx == 32:
            sig = np.log(mu) / 0.05
            assert abs(sig.real / s.real - 1.0) < 0.01 and abs(sig.imag / s.imag - 1.0) < 0.01
            # the damping is not friction alone: conduction adds 0.066 to 0.05 (error here: 2e-4)
            _, _, _, s_ad = sound_cubic(k=math.pi, **SOUND)
            assert abs(sig.real - s_ad.real) > 50 * abs(sig.real - s.real)
    assert errs[32] < 2e-3 and errs[16] / errs[32] > 3.0, errs


@pytest.mark.slow
def test_sound_wave_converges_in_space_and_time():
    """Space: nx = 16, 32, 64 at fixed dt (semi-discrete rate); time: dt = 0.1, 0.05, 0.025 at nx = 32,
    the Crank-Nicolson error of ``log(mu)/dt`` against the semi-discrete rate falls at second order."""
    e_space = []
    for nx in (16, 32, 64):
        s, mu, _, _ = sound_run(nx, 0.05)
        e_space.append(abs(semi_discrete(mu, 0.05) / s - 1.0))
    assert e_space[0] / e_space[1] > 3.0 and e_space[1] / e_space[2] > 3.0, e_space
    e_time = []
    for dt in (0.1, 0.05, 0.025):
        s, mu, _, _ = sound_run(32, dt)
        e_time.append(abs(np.log(mu) / dt / semi_discrete(mu, dt) - 1.0))
    p = [math.log2(a / b) for a, b in zip(e_time[:-1], e_time[1:])]
    assert all(abs(q - 2.0) < 0.2 for q in p), (e_time, p)


# --------------------------------------------------------------------------- (b) tau -> 0
def _trajectory(model: str, times, nx: int = 8, dt: float = 2.0, tau: float = 1.0, **kw):
    """Density dofs and Yc at ``times`` of a fixed-dt run from the strip + 5 % noise at Delta = 1."""
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.0, nx=nx, model=model, tau=tau, adaptive=False, dt0=dt,
                       noise=0.05, seed=1, **kw)
    evo = Evolution(cfg, MPI.COMM_SELF)
    evo.set_initial_state()
    n0, out, t = evo.nt_owned().copy(), [], 0.0
    for T in times:
        while t < T - 1e-9:
            assert evo.step(dt).converged
            evo.accept()
            t += dt
        out.append((evo.nt_owned().copy(), evo.diagnostics()["Yc"]))
    return n0, out


def friction_distance(taus, times=(20.0, 50.0, 100.0), nx: int = 8, **kw):
    """``max_t ||nt_inertial(t) - nt_friction(t)||_2 / ||nt_friction(t) - nt(0)||_2`` for each tau (same mesh,
    same initial state, the same fixed steps)."""
    n0, fr = _trajectory("friction", times, nx=nx, **kw)
    d = []
    for tau in taus:
        _, ine = _trajectory("inertial", times, nx=nx, tau=tau, **kw)
        d.append(max(np.linalg.norm(a[0] - b[0]) / np.linalg.norm(b[0] - n0) for a, b in zip(ine, fr)))
    return d


def test_small_tau_recovers_the_friction_trajectory():
    """(b) The difference to the friction model falls like tau down to the mesh's floor (measured at nx = 8,
    dt = 2, t <= 100: 0.18, 2.0e-2, 1.8e-3 for tau = 10, 1, 0.1; 3.7e-4 at 0.01 and 1e-3, the floor below):
    a factor > 7 per decade."""
    d = friction_distance((10.0, 1.0, 0.1))
    assert d[0] > 0.05                             # tau = 10 is a different trajectory ...
    for a, b in zip(d[:-1], d[1:]):
        assert a / b > 7.0, d                      # ... and the difference is O(tau)


@pytest.mark.slow
def test_friction_limit_floor_falls_with_the_mesh():
    """The floor of (b) at tau -> 0 (tau = 1e-6): the inertial model's force is the gradient of the nodal
    driving pressure P = p + q (a discrete gradient), the friction model's flux the pointwise
    ``p grad(log p) + grad q``, and the DG0 j's energy flux a cell mean: they differ by O(h^2), so the floor
    falls with the mesh (measured 3.7e-4 at nx = 8, 8.3e-5 at 16, 2.1e-5 at 32: ratios 4.5, 3.9)."""
    tight = dict(newton_rtol=1e-13, newton_stol=1e-13)
    f8 = friction_distance((1e-6,), nx=8, **tight)[0]
    f16 = friction_distance((1e-6,), nx=16, **tight)[0]
    assert f8 < 1e-3 and f8 / f16 > 3.0, (f8, f16)


# --------------------------------------------------------------------------- (e) runs: theta, mass, rest, resume, MPI
@pytest.mark.parametrize("theta", [0.5, 1.0])
def test_theta_runs_conserve_mass_and_relax_to_rest(theta):
    """Below threshold (Delta = 0.7) an adaptive inertial run (tau = 10, 10 % noise) with theta = 1/2 and 1 keeps
    the mass to round-off and ends at rest, the friction model's steady state (the shooting strip, test_evolve):
    the mass flux vanishes against its size in the transient and the pressure is uniform.

    theta = 1 (L-stable) reaches ``--until-steady`` at 1e-8.  Crank-Nicolson keeps an undamped oscillation of
    period 2 dt (its factor -> -1 for the stiff modes, e.g. the friction mode of j at dt >> eps) at the level
    the step control tolerates (measured at rtol = 1e-3: |j| = 6.4e-3 D P_strip, relative p 6.5e-4; it falls
    with rtol: test_crank_nicolson_rest_follows_the_tolerance), so there the test is a long run and looser bounds.
    """
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=0.7, nx=8, ny=4, model="inertial", tau=10.0, theta=theta,
                       noise=0.1, seed=3)
    evo = Evolution(cfg, MPI.COMM_SELF)
    run = Runner(evo, progress=False)
    run.run(t_end=200.0)
    j_max = np.max(np.hypot(*[evo.mass_flux()[c] for c in ("jx", "jy")]))     # the transient's flux
    if theta == 1.0:
        res = run.run(t_end=1e5, until_steady=True, steady_tol=1e-8)
        assert res.steady and res.t_end > 1e3            # not the start at rest (j = 0) mistaken for steady
    else:
        res = run.run(t_end=2e4)
    assert res.mass_drift < 50 * np.finfo(float).eps * res.steps ** 0.5
    j = np.max(np.hypot(*[evo.mass_flux()[c] for c in ("jx", "jy")]))
    p = evo.nodal_fields()["p"]
    if theta == 1.0:
        assert j < 1e-4 * j_max and np.ptp(p) / np.mean(p) < 1e-5
    else:
        assert j < 2e-2 * evo.j_scale and np.ptp(p) / np.mean(p) < 2e-3
    assert res.n_clusters_final == 1 and abs(res.Yc_final) < 1e-4


@pytest.mark.slow
def test_crank_nicolson_rest_follows_the_tolerance():
    """The residual motion of a Crank-Nicolson run at rest is the step control's tolerance: 10x smaller rtol,
    > 3x smaller |j| and > 5x smaller p variation (measured 3.6e-3 -> 8.5e-4 of D P_strip, 8.9e-4 -> 4.7e-5)."""
    out = []
    for rtol in (1e-3, 1e-4):
        cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=0.7, nx=8, ny=4, model="inertial", tau=10.0, theta=0.5,
                           noise=0.1, seed=3, rtol=rtol)
        evo = Evolution(cfg, MPI.COMM_SELF)
        Runner(evo, progress=False).run(t_end=2e4)
        p = evo.nodal_fields()["p"]
        out.append((np.max(np.hypot(*[evo.mass_flux()[c] for c in ("jx", "jy")])), np.ptp(p) / np.mean(p)))
    assert out[0][0] / out[1][0] > 3 and out[0][1] / out[1][1] > 5, out


def test_start_at_rest_is_not_steady():
    """A start at rest (j = 0, so d nt/dt = 0 at first; uniform p, so no force either) is not a steady state:
    its energy balance is off, so p moves first, then j; the steady test sees p + q and the change of the
    inertial force (Evolution.flux_rate).  At the relaxed state the flux is at rest too."""
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=0.7, nx=6, ny=2, model="inertial", tau=1000.0, noise=0.01)
    evo = Evolution(cfg, MPI.COMM_SELF)
    run = Runner(evo, progress=False)
    res = run.run(t_end=1e6, until_steady=True)
    assert run.series[1]["rate"] > 1e-3          # the first step: the pressure's rate
    assert res.steady and res.t_end > 1e3
    j = evo.mass_flux()
    assert np.max(np.hypot(j["jx"], j["jy"])) < 1e-3 * evo.j_scale


def test_inertial_resume_equals_unbroken_run(tmp_path):
    """Checkpoint/--resume of an inertial run: the continuation is bit-identical (fields, times, Yc)."""
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=6, ny=6, seed=2, noise=0.05, model="inertial", tau=100.0)
    kw = dict(checkpoint_every=5, snapshot_every=5, progress=False)
    full = Runner(Evolution(cfg), out=tmp_path / "a", **kw)
    ra = full.run(t_end=2000.0)
    Runner(Evolution(cfg), out=tmp_path / "b", **kw).run(t_end=2000.0, max_steps=12)
    resumed = Runner(Evolution(cfg), out=tmp_path / "b", **kw)
    rb = resumed.run(t_end=2000.0, resume=True)
    assert rb.steps == ra.steps > 12
    assert np.array_equal(resumed.evo.u_n.x.array, full.evo.u_n.x.array)        # j included
    assert [r["t"] for r in resumed.series] == [r["t"] for r in full.series]
    assert [r["Yc"] for r in resumed.series] == [r["Yc"] for r in full.series]
    # the checkpoint of the friction model (or of another tau) is refused
    from fegran.base.errors import ParameterError

    for other in (dict(model="friction"), dict(tau=10.0)):
        c2 = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=6, ny=6, seed=2, noise=0.05,
                          **{**dict(model="inertial", tau=100.0), **other})
        with pytest.raises(ParameterError):
            Runner(Evolution(c2), out=tmp_path / "b", progress=False).run(t_end=3000.0, resume=True)


@pytest.mark.mpi
def test_inertial_mpi_two_ranks_match_serial(tmp_path, fegran_cmd):
    """The same inertial run on 2 ranks gives the serial numbers: the advection's interior-facet term
    needs the facets on the partition boundary, which dolfinx's default ghost mode (shared_facet) provides."""
    if shutil.which("mpirun") is None:
        pytest.skip("no mpirun")
    argv = ["evolve", "--f", "0.03", "--delta", "1.2", "--nx", "6", "--t-end", "1000", "--json", "--no-progress",
            "--snapshot-every", "20", "--model", "inertial", "--tau", "100", "--noise", "0.05", "--no-vtk"]
    out = serial_and_two_ranks(fegran_cmd, argv, tmp_path)
    assert out[1]["model"] == out[2]["model"] == "inertial"
    assert out[2]["steps"] == out[1]["steps"] > 10
    assert abs(out[1]["Yc_final"]) > 1e-4                      # the noise moved the cluster: Yc is not round-off
    assert out[2]["Yc_final"] == pytest.approx(out[1]["Yc_final"], rel=1e-8, abs=1e-12)
    assert out[2]["z_min_final"] == pytest.approx(out[1]["z_min_final"], rel=1e-10)
    assert out[2]["mass_drift"] < 1e-13


# --------------------------------------------------------------------------- (d) relaxation; the upwind share
def _broken_steady_state(nx: int, sign: float) -> float:
    """Yc of the steady solver's broken state at Delta = 1.0, f = 0.030 on the run's mesh (nx x nx, beta = 3),
    from the strip plus the critical mode (amplitude 8, test_steady2d), on the run's side."""
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    p = SteadyProblem(L_PAPER, 0.030, 1.0, nx=nx, ny=nx, beta=3.0, comm=MPI.COMM_SELF)
    p.initial_guess(perturb=8.0 * sign)
    assert SteadySolver(p).solve().converged
    return p.Yc()


def _relax(nx: int = 24, **kw):
    """An adaptive run at Delta = 1.0, f = 0.030 (strip + 1 % noise) until steady: (result, series, seconds)."""
    cfg = EvolveConfig(L=L_PAPER, f=0.030, delta=1.0, nx=nx, noise=0.01, seed=1, **kw)
    evo = Evolution(cfg, MPI.COMM_SELF)
    run = Runner(evo, progress=False)
    res = run.run(t_end=1e6, until_steady=True)
    return res, run.series


@pytest.mark.slow
def test_relaxation_to_the_steady_broken_state_and_upwind_independence():
    """(d) Delta = 1.0, f = 0.030, default mesh (24 x 24): the inertial run (default tau = 1000, and tau = 10)
    relaxes to the steady solver's broken state, |Yc| to 2 % (measured 1.0 %: the two P1 discretisations, in
    nt here and in z there, differ by that much; the friction model's run is 1.1 % off);
    and the upwind share of the momentum advection (1, 0.5, 0 = central) does not change Yc(t) (at common
    times, relative to max |Yc|), the cluster count or the relaxed state."""
    import time

    runs = {}
    for key, kw in {"tau1000": {}, "tau1000_up0.5": dict(upwind=0.5), "tau1000_up0": dict(upwind=0.0),
                    "tau10": dict(tau=10.0)}.items():
        t0 = time.perf_counter()
        res, series = _relax(model="inertial", **kw)
        runs[key] = (res, series, time.perf_counter() - t0)
        assert res.steady and res.n_clusters_final == 1 and res.mass_drift < 1e-13
    yc_steady = _broken_steady_state(24, np.sign(runs["tau1000"][0].Yc_final))
    summary = {}
    for key, (res, series, sec) in runs.items():
        summary[key] = dict(Yc=res.Yc_final, rel=abs(res.Yc_final / yc_steady) - 1.0, t_end=res.t_end,
                            steps=res.steps, seconds=sec)
        assert abs(res.Yc_final / yc_steady - 1.0) < 0.02, (key, res.Yc_final, yc_steady)
    # the upwind share: Yc(t) on common times, the cluster counts, the relaxed state
    ref_t = np.array([r["t"] for r in runs["tau1000"][1]])
    ref_y = np.array([r["Yc"] for r in runs["tau1000"][1]])
    for key in ("tau1000_up0.5", "tau1000_up0"):
        s = runs[key][1]
        t, y = np.array([r["t"] for r in s]), np.array([r["Yc"] for r in s])
        tc = ref_t[ref_t <= min(t[-1], ref_t[-1])]
        dy = np.max(np.abs(np.interp(tc, t, y) - np.interp(tc, ref_t, ref_y))) / np.max(np.abs(ref_y))
        summary[key]["dYc_t"] = dy
        summary[key]["dYc_final"] = abs(runs[key][0].Yc_final / runs["tau1000"][0].Yc_final - 1.0)
        assert dy < 0.02 and summary[key]["dYc_final"] < 1e-3, summary
        assert {r["n_clusters"] for r in s} == {r["n_clusters"] for r in runs["tau1000"][1]} == {1}
    print("relaxation summary", json.dumps(dict(summary, Yc_steady=yc_steady)))


def _yc_series(monkeypatch, nx: int, upwind: float = 1.0, advection: bool = True):
    """(t, Yc, z_min, clusters) of an adaptive inertial run (tau = 1000) at Delta = 1.2 from the strip + 5 % noise
    to t = 2e4 (the broken state); ``advection=False``: the momentum advection scaled by 1e-30 (off)."""
    from fegran.evolve.forms import InertialForms

    orig = InertialForms.advection
    if not advection:
        monkeypatch.setattr(InertialForms, "advection", lambda self, *a: 1e-30 * orig(self, *a))
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=nx, model="inertial", tau=1000.0, upwind=upwind,
                       noise=0.05, seed=1)
    run = Runner(Evolution(cfg, MPI.COMM_SELF), progress=False)
    run.run(t_end=2e4)
    monkeypatch.setattr(InertialForms, "advection", orig)
    return tuple(np.array([r[k] for r in run.series]) for k in ("t", "Yc", "z_min", "n_clusters"))


@pytest.mark.slow
def test_upwind_share_is_small_against_the_advection_and_falls_with_the_mesh(monkeypatch):
    """Stabilisation: the upwind share of the momentum-advection flux changes Yc(t) (max over common times,
    relative to max |Yc|) far less than the whole advection term does, and less on the finer mesh (the upwind
    flux's numerical diffusion is O(h |v|)).  Measured, Delta = 1.2, tau = 1000, strip + 5 % noise to t = 2e4:
    nx = 8: upwind 0.5 / 0 (central) 1.9e-3 / 2.0e-3, no advection 8.8e-3; nx = 16: 8.1e-4 / 1.3e-3, 7.8e-3."""
    def diff(a, b):
        tc = a[0][a[0] <= b[0][-1]]
        return np.max(np.abs(np.interp(tc, b[0], b[1]) - np.interp(tc, a[0], a[1]))) / np.max(np.abs(a[1]))

    d = {}
    for nx in (8, 16):
        ref = _yc_series(monkeypatch, nx)
        half, central = _yc_series(monkeypatch, nx, upwind=0.5), _yc_series(monkeypatch, nx, upwind=0.0)
        off = _yc_series(monkeypatch, nx, advection=False)
        d[nx] = (diff(ref, half), diff(ref, central), diff(ref, off))
        assert max(d[nx][:2]) < 0.3 * d[nx][2], d                 # the share is a small part of the term ...
        assert set(ref[3]) == set(half[3]) == set(central[3]) == {1}
    assert d[16][0] < d[8][0] and d[16][1] < d[8][1], d              # ... and falls with the mesh


@pytest.mark.parametrize("bad", [["--tau", "-1"], ["--tau", "nan"], ["--upwind", "2"], ["--model", "euler"]])
def test_cli_bad_inertial_input_exit_2_nothing_written(tmp_path, fegran_cmd, bad):
    out = tmp_path / "never"
    argv = fegran_cmd + ["evolve", "--delta", "1.2", "--t-end", "10", "--nx", "6", "--model", "inertial",
                         "--out", str(out), "--json"] + bad
    p = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert not out.exists()
    assert json.loads(p.stdout)["ok"] is False
