"""Logging and process-wide state of the command line and the figure modules.

fegran logs through its own logger only, adds its handler once however often
``main`` runs, leaves the root logger's level and handlers alone, and keeps
the JIT's compiler lines (INFO records on the root logger) off stderr unless
``-v``.  Importing the figure modules and drawing a figure chooses no
matplotlib backend and imports no pyplot.
"""
import logging
import os
import subprocess
import sys

from fegran import cli

FEGRAN = [sys.executable, "-m", "fegran"]


def test_main_twice_one_handler_root_untouched(capsys):
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    for _ in range(3):
        assert cli.main(["strip", "--L", "12500", "--f", "0.03", "--json"]) == 0
    capsys.readouterr()
    # fegran's own handler once (other tests may have added pytest's capture handlers to the logger)
    assert sum(isinstance(h, cli._Stderr) for h in logging.getLogger("fegran").handlers) == 1
    assert root.level == level and root.handlers == handlers


def test_root_records_below_warning_are_dropped_unless_verbose():
    cli.configure_logging(False)
    root = logging.getLogger()
    rec = lambda lvl, name="root": logging.LogRecord(name, lvl, __file__, 1, "x86_64-linux-gnu-gcc ...", None, None)  # noqa: E731
    assert not root.filter(rec(logging.INFO))                   # the JIT's compiler line
    assert root.filter(rec(logging.WARNING))                    # warnings still show
    cli.configure_logging(True)
    assert root.filter(rec(logging.INFO))
    cli.configure_logging(False)


def test_jit_compiler_lines_silent_unless_verbose(tmp_path):
    """A fresh JIT cache forces compilation: no compiler line on stderr by default, all of them with -v."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    args = FEGRAN + ["strip", "--method", "fe", "--cells", "8", "--degree", "1", "--f", "0.03", "--json"]
    quiet = subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)
    assert quiet.returncode == 0, quiet.stderr
    assert "gcc" not in quiet.stderr and "INFO:root" not in quiet.stderr
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache2")
    loud = subprocess.run(args + ["-v"], env=env, capture_output=True, text=True, timeout=600)
    # Does this stack's JIT log compiler lines at all?  (dolfinx 0.5's ffcx runs cffi verbosely on
    # the root logger; 0.9's is silent.)  Probe it without fegran, with the root logger at INFO.
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache3")
    probe = subprocess.run([sys.executable, "-c", (
        "import logging; logging.basicConfig(level=logging.INFO)\n"
        "from mpi4py import MPI; import ufl, dolfinx.fem, dolfinx.mesh\n"
        "from fegran.base.dolfinx_compat import function_space\n"
        "m = dolfinx.mesh.create_unit_interval(MPI.COMM_SELF, 2); V = function_space(m, 1)\n"
        "u, v = ufl.TrialFunction(V), ufl.TestFunction(V); dolfinx.fem.form(u * v * ufl.dx)\n")],
        env=env, capture_output=True, text=True, timeout=600)
    assert probe.returncode == 0, probe.stderr
    assert loud.returncode == 0
    assert ("gcc" in loud.stderr) == ("gcc" in probe.stderr)     # -v shows what the JIT says, all of it


def test_figure_modules_choose_no_backend():
    code = ("import sys, matplotlib\n"
            "b0 = dict.__getitem__(matplotlib.rcParams, 'backend')\n"
            "import fegran.figures.base, fegran.figures.branch, fegran.figures.evolution, fegran.figures.fields, fegran.reproduce\n"
            "from fegran.figures.base import new_figure\n"
            "fig, ax = new_figure(figsize=(2, 2)); ax.plot([0, 1]); fig.canvas.draw()\n"
            "assert dict.__getitem__(matplotlib.rcParams, 'backend') is b0, 'backend changed'\n"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
