"""What the steps of :mod:`fegran.api` return: a :class:`Result` whose ``as_dict()`` is the command's ``--json``.

Results with fields write them: :class:`SteadyResult`, :class:`BranchResult` (the end state of
each branch), :class:`StateSetResult` (each state) and :class:`EvolveRun` (the final state of a
run) have ``to_xdmf(path)`` and ``to_vtk(path)``; an :class:`EvolveRun` keeps its time series in
memory (:attr:`~fegran.api.EvolveRun.series`), also without an output directory.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Union

import numpy as np

from fegran.base.io import write_state, write_vtk, write_vtk_functions, write_xdmf_functions
from fegran.base.jsonutil import jsonable

PathLike = Union[str, Path]


class Result:
    """The outcome of one step: ``as_dict()`` is the ``--json`` answer of the same command.

    The entries read as items (``r["k_c"]``) or attributes (``r.k_c``); ``step`` names the step,
    ``raw`` holds the subpackage's own result object where there is one (e.g. the
    :class:`~fegran.strip.shooting.StripState` of :func:`~fegran.api.strip`).
    """

    def __init__(self, step: str, data: Dict[str, Any], raw: Any = None):
        self.step = step
        self._data = data
        self.raw = raw

    def as_dict(self) -> dict:
        """The plain-JSON dictionary (numpy values as Python numbers, NaN as ``None``)."""
        return jsonable(self._data)

    def __getitem__(self, key: str):
        return self._data[key]

    def __contains__(self, key: str) -> bool:
        return key in self._data

    def keys(self):
        return self._data.keys()

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __getattr__(self, name: str):
        data = self.__dict__.get("_data")
        if data is not None and name in data:
            return data[name]
        raise AttributeError(f"{type(self).__name__!s} of {self.__dict__.get('step')!s} has no entry {name!r}")

    def __repr__(self) -> str:
        head = ", ".join(f"{k}={v!r}" for k, v in list(self._data.items())[:6]
                         if not isinstance(v, (list, dict)))
        return f"<{type(self).__name__} {self.step}: {head}, ...>"


class SteadyResult(Result):
    """A 2D steady state (:func:`~fegran.api.steady`); ``problem`` is the solved
    :class:`~fegran.steady.problem.SteadyProblem` (its ``z`` is the state)."""

    def __init__(self, data: dict, problem, solve=None):
        super().__init__("steady", data, raw=solve)
        self.problem = problem

    def to_xdmf(self, path: PathLike) -> Path:
        """z, n, T, psi on the physical box as XDMF (+ .h5).  Collective."""
        return write_state(Path(path), self.problem)

    def to_vtk(self, path: PathLike) -> Path:
        """The same fields as VTK: ``path.vtu`` (``.pvtu`` + one piece per rank under MPI).  Collective."""
        return write_vtk(Path(path).with_suffix(""), self.problem)


class BranchResult(Result):
    """The continuation in Delta (:func:`~fegran.api.continuation`): ``raw`` is the
    :class:`~fegran.continuation.records.ContinuationResult`; ``failed`` is true when a branch
    stopped because Newton failed down to the smallest step (the command's exit code 3)."""

    def __init__(self, data: dict, raw, driver, failed: bool):
        super().__init__("continuation", data, raw=raw)
        self.driver = driver
        self.failed = failed

    def _end(self, sign: int):
        for b in self.raw.branches:
            if b.sign == sign and b.end_state is not None:
                self.driver.set_state(b.end_state)
                return self.driver.problem
        raise ValueError(f"no end state on the branch of sign {sign:+d}")

    def to_xdmf(self, path: PathLike, sign: int = +1) -> Path:
        """The last state of the branch ``+Yc`` (``sign=+1``) or ``-Yc`` as XDMF.  Collective."""
        return write_state(Path(path), self._end(sign))

    def to_vtk(self, path: PathLike, sign: int = +1) -> Path:
        """The same state as VTK (``.vtu``, or ``.pvtu`` + pieces under MPI).  Collective."""
        return write_vtk(Path(path).with_suffix(""), self._end(sign))


class StateSetResult(Result):
    """Every steady state found by deflation (:func:`~fegran.api.states`); ``raw`` is the
    :class:`~fegran.continuation.states.StatesResult`, ``search`` the
    :class:`~fegran.continuation.states.StateSearch` that holds the problem."""

    def __init__(self, data: dict, raw, search):
        super().__init__("states", data, raw=raw)
        self.search = search

    def _state(self, index: int):
        for s in self.raw.states:
            if s.index == index:
                self.search.set_state(s)
                return self.search.problem
        raise ValueError(f"no state with index {index}")

    def to_xdmf(self, path: PathLike, index: int = 0) -> Path:
        """State ``index`` as XDMF.  Collective."""
        return write_state(Path(path), self._state(index))

    def to_vtk(self, path: PathLike, index: int = 0) -> Path:
        """State ``index`` as VTK.  Collective."""
        return write_vtk(Path(path).with_suffix(""), self._state(index))


class EvolveRun(Result):
    """A time-dependent run (:func:`~fegran.api.evolve`).

    :attr:`series` is the run's time series in memory, one array per column
    (``t, dt, Yc, n_clusters, z_min, mass, rate, ...``), whether or not an
    output directory was given (``as_dict()["series"]`` is the CSV file's path,
    as in the command's JSON).  ``evolution`` is the
    :class:`~fegran.evolve.model.Evolution` at the final time, ``raw`` the
    :class:`~fegran.evolve.output.EvolveResult`.
    """

    def __init__(self, data: dict, raw, runner):
        super().__init__("evolve", data, raw=raw)
        self.runner = runner
        self.evolution = runner.evo

    @property
    def series(self) -> Dict[str, np.ndarray]:
        rows: List[dict] = self.runner.series
        keys = list(rows[0]) if rows else []
        return {k: np.array([r[k] for r in rows], dtype=float) for k in keys}

    def _fields(self) -> list:
        import dolfinx.fem

        e = self.evolution
        u = e.u_n.x.array
        nt = dolfinx.fem.Function(e.V0, name="density")
        T = dolfinx.fem.Function(e.V0, name="temperature")
        nt.x.array[:] = u[e.map_n]
        T.x.array[:] = np.exp(u[e.map_p]) * e.crs.t(1.0 / nt.x.array)
        return [nt, T]

    def to_xdmf(self, path: PathLike) -> Path:
        """The final density ``n/n_c`` and temperature as XDMF (+ .h5).  Collective."""
        return write_xdmf_functions(Path(path), self.evolution.msh, self._fields(), t=self.runner.t)

    def to_vtk(self, path: PathLike) -> Path:
        """The same fields as VTK (``.vtu``, or ``.pvtu`` + pieces under MPI).  Collective."""
        return write_vtk_functions(Path(path).with_suffix(""), self._fields(), self.evolution.comm,
                                   t=self.runner.t)


__all__ = ["Result", "SteadyResult", "BranchResult", "StateSetResult", "EvolveRun"]
