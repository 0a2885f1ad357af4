"""Property-based hostile input (issue 10): hypothesis draws command lines over wide ranges.

For ``strip``, ``stability``, ``steady`` and ``evolve`` on tiny meshes, each
argument is drawn from plausible values *and* from finite, infinite, NaN,
huge, negative, empty and non-numeric ones.  Whatever is drawn, the real CLI
(a subprocess with a timeout: a hang fails) must answer in one of three ways:

* exit 0 and exactly one strict JSON object on stdout,
* exit 2 and an error line on stderr naming one of the options given,
* exit 3 and one strict JSON object that reports the non-convergence,

and never with a traceback.  The default profile (a few examples per command,
fixed seed, about 1-2 minutes) runs in the default suite; ``FEGRAN_HYPOTHESIS=slow``
or ``pytest -m slow`` runs :func:`test_hostile_cli_many` with many random examples.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from conftest import json_failure

FEGRAN = [sys.executable, "-m", "fegran"]
TIMEOUT = 90                 # seconds per command line; every valid draw is a tiny problem (a few s)

# --------------------------------------------------------------------------- values
WILD_TEXT = st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400", "-1e400", "0", "-0", "", "abc", "1,5", "0x10",
                             "1e-320", "1.7976931348623157e308", " ", "--", "1e5", "-1"])
WILD_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e6, 1e6), WILD_TEXT)
WILD_INT = st.one_of(st.integers(-10**12, 10**12), st.sampled_from(["1.5", "nan", "", "abc", "1e3", str(2**70)]),
                     WILD_TEXT)


def _text(v) -> str:
    return v if isinstance(v, str) else repr(v)


def opt(name, plausible, wild):
    """An option: its name, a plausible value strategy and a wild one."""
    return name, plausible, wild


def command(prog, *opts, fixed=()):
    """``[prog, *fixed, --name=value ...]`` and the names given.

    Half the draws use plausible values only (they mostly run: exit 0 or 3);
    the other half give each option, independently, no value, a plausible one
    or a wild one.  Values use the ``--name=value`` form, so that ``-inf`` is
    not taken for an option.
    """
    @st.composite
    def build(draw):
        hostile = draw(st.sampled_from([False, True]))
        argv = [prog, *fixed]
        names = []
        for name, plausible, wild in opts:
            kind = draw(st.sampled_from(["absent", "plausible", "wild"])) if hostile else \
                draw(st.sampled_from(["absent", "plausible"]))
            if kind == "absent":
                continue
            v = draw(wild if kind == "wild" else plausible)
            argv.append(f"--{name}={_text(v)}")
            names.append(name)
        return argv + ["--json"], names
    return build()


L_ = opt("L", st.sampled_from([12500.0, 8000.0, 20000.0, 5e3]),
         st.one_of(WILD_FLOAT, st.floats(1e5, 1e300), st.floats(1e-300, 1.0)))
F_ = opt("f", st.floats(0.005, 0.035), WILD_FLOAT)
A_ = opt("a", st.floats(0.0, 0.9), WILD_FLOAT)
CRS_ = opt("crs", st.sampled_from(["grossman", "jr"]), st.sampled_from(["", "GROSSMAN", "x"]))
CELLS_ = opt("cells", st.integers(4, 120), WILD_INT)
DELTA_ = opt("delta", st.floats(0.2, 1.5), WILD_FLOAT)

STRIP = command("strip", L_, F_, A_, CRS_, CELLS_, opt("method", st.sampled_from(["shooting", "fe"]),
                                                        st.sampled_from(["", "euler"])))
STABILITY = command("stability", L_, F_, A_, CRS_, CELLS_, opt("degree", st.sampled_from([1, 2]), WILD_INT))
STEADY = command("steady", L_, F_, CRS_, DELTA_,
                 opt("nx", st.integers(2, 8), WILD_INT), opt("ny", st.integers(2, 6), WILD_INT),
                 opt("beta", st.floats(0.0, 4.0), WILD_FLOAT), opt("perturb", st.floats(-3.0, 3.0), WILD_FLOAT),
                 opt("max-it", st.integers(1, 20), WILD_INT), opt("degree", st.sampled_from([1, 2]), WILD_INT),
                 fixed=["--delta=0.7", "--nx=6", "--ny=4"])
EVOLVE = command("evolve", L_, F_, DELTA_,
                 opt("nx", st.integers(2, 5), WILD_INT), opt("t-end", st.floats(1e-5, 3e-3), WILD_FLOAT),
                 opt("theta", st.floats(0.5, 1.0), WILD_FLOAT), opt("noise", st.floats(0.0, 0.3), WILD_FLOAT),
                 opt("seed", st.integers(0, 2**32 - 1), WILD_INT), opt("dt0", st.floats(1e-5, 1e-3), WILD_FLOAT),
                 opt("rtol", st.floats(1e-4, 1e-1), WILD_FLOAT), opt("D", st.floats(0.1, 10.0), WILD_FLOAT),
                 opt("beta", st.floats(0.0, 4.0), WILD_FLOAT),
                 fixed=["--delta=0.5", "--nx=4", "--t-end=1e-3", "--no-png", "--no-progress"])


# --------------------------------------------------------------------------- the property
def strict(text: str):
    def no_constants(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=no_constants)


def check_outcome(argv, names, tmp):
    prog = argv[0]
    if prog == "evolve":
        argv = argv + [f"--out={tmp}/run"]
    try:
        pr = subprocess.run(FEGRAN + argv, capture_output=True, text=True, timeout=TIMEOUT, env=dict(os.environ))
    except subprocess.TimeoutExpired:
        pytest.fail(f"hang: fegran {' '.join(argv)} did not end within {TIMEOUT} s")
    where = f"fegran {' '.join(argv)}\nexit {pr.returncode}\nstderr: {pr.stderr[-3000:]}"
    assert "Traceback" not in pr.stderr, where
    assert pr.returncode in (0, 2, 3), where
    if pr.returncode == 0:
        out = strict(pr.stdout)
        assert isinstance(out, dict), where
        if prog in ("steady",):
            assert out["converged"] is True, where
    elif pr.returncode == 2:
        lines = [ln for ln in pr.stderr.splitlines() if f"fegran {prog}: error:" in ln]
        assert len(lines) == 1, where
        msg = lines[0]
        given_names = set(names) | {"L", "f", "delta", "nx", "ny", "t-end", "out", "resume"}   # (+ defaults)
        assert any(f"{n} must be" in msg or f"--{n}" in msg or f"{n.replace('-', '_')} must be" in msg
                   for n in given_names) or "argument" in msg, where
        if "--json" in argv:
            assert msg == json_failure(pr.stdout, 2)["error"], where
        else:
            assert pr.stdout == "", where
    else:
        out = strict(pr.stdout)
        assert out.get("converged") is False and out.get("error"), where
    return pr.returncode


PROFILE = dict(deadline=None, database=None, derandomize=True, print_blob=True,
               suppress_health_check=list(HealthCheck))
N_DEFAULT = {"strip": 15, "stability": 12, "steady": 15, "evolve": 15}


@pytest.mark.parametrize("prog,strategy", [("strip", STRIP), ("stability", STABILITY), ("steady", STEADY),
                                           ("evolve", EVOLVE)])
def test_hostile_cli(tmp_path_factory, prog, strategy):
    @settings(max_examples=N_DEFAULT[prog], **PROFILE)
    @given(strategy)
    def prop(drawn):
        argv, names = drawn
        check_outcome(argv, names, tmp_path_factory.mktemp(prog))

    prop()


@pytest.mark.slow
@pytest.mark.parametrize("prog,strategy", [("strip", STRIP), ("stability", STABILITY), ("steady", STEADY),
                                           ("evolve", EVOLVE)])
def test_hostile_cli_many(tmp_path_factory, prog, strategy):
    n = int(os.environ.get("FEGRAN_HYPOTHESIS_EXAMPLES", "60"))

    @settings(max_examples=n, **dict(PROFILE, derandomize=False))
    @given(strategy)
    def prop(drawn):
        argv, names = drawn
        check_outcome(argv, names, tmp_path_factory.mktemp(prog))

    prop()


def test_wild_values_are_really_drawn():
    """The strategies reach the hostile corners (not only plausible values)."""
    seen = set()

    @settings(max_examples=300, database=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(STEADY)
    def collect(drawn):
        for a in drawn[0]:
            v = a.split("=", 1)[1] if "=" in a else None
            if v is None:
                continue
            try:
                x = float(v)
            except ValueError:
                seen.add("non-numeric")
                continue
            if math.isnan(x):
                seen.add("nan")
            elif math.isinf(x):
                seen.add("inf")
            elif abs(x) > 1e6:
                seen.add("huge")
            elif x < 0:
                seen.add("negative")
    collect()
    assert seen >= {"non-numeric", "nan", "inf", "huge", "negative"}, seen
