"""Output of a run: the per-step series, snapshots (XDMF, VTK, PNG hook), the progress bar, and their cadence."""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io
import dolfinx.mesh

from fegran.base import dolfinx_compat as compat
from fegran.base.atomic import atomic_path, write_text
from fegran.base.jsonutil import dumps


#: the columns of a run's time series (one row per accepted step; ``series.csv``)
SERIES_KEYS = ["step", "t", "dt", "Yc", "n_clusters", "z_min", "mass", "rate", "newton_its"]


@dataclass
class EvolveResult:
    """Summary of a run (the CLI's JSON)."""

    t_end: float
    steps: int
    rejected: int
    mass0: float
    mass_final: float
    mass_drift: float            #: max over the run of ``|M(t) - M(0)|/M(0)``
    Yc_final: float
    n_clusters_final: int
    z_min_final: float
    rate_final: float
    steady: bool
    wall_time: float             #: seconds, summed over resumed segments
    steps_per_second: float
    series_csv: Optional[str] = None
    series_json: Optional[str] = None
    xdmf: Optional[str] = None
    vtk: Optional[str] = None    #: the .pvd time series of the snapshots (same fields as the XDMF)
    snapshots: List[dict] = field(default_factory=list)
    config: dict = field(default_factory=dict)
    stopped_by: str = "t-end"    #: "t-end", "steady", or "t-max" (--until-steady capped by the time limit)

    def as_dict(self) -> dict:
        return asdict(self)


class _Progress:
    """tqdm on stderr (rank 0), or nothing."""

    def __init__(self, enabled: bool, total: Optional[float], t0: float):
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=t0, unit="t", file=sys.stderr, mininterval=1.0,
                                bar_format="{l_bar}{bar}| t={n:.4g}/{total_fmt} [{elapsed}<{remaining}]{postfix}"
                                if total else "t={n:.4g} [{elapsed}]{postfix}")
            except ImportError:            # tqdm is optional ([viz] extra)
                self.bar = None
        self._t = t0

    def update(self, t: float, **post):
        if self.bar is None:
            return
        self.bar.update(t - self._t)
        self._t = t
        self.bar.set_postfix({k: (f"{v:.3g}" if isinstance(v, float) else v) for k, v in post.items()}, refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _csv_field(v) -> str:
    """A CSV field: empty where a value does not exist (None, NaN, inf), never ``nan``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return repr(v)


def _write_series(out: Path, series: List[dict]) -> Tuple[Path, Path]:
    csv = out / "series.csv"
    keys = SERIES_KEYS + (["mode_amplitude"] if series and "mode_amplitude" in series[0] else [])
    lines = [",".join(keys)] + [",".join(_csv_field(r[k]) for k in keys) for r in series]
    write_text(csv, "\n".join(lines) + "\n")
    js = out / "series.json"
    write_text(js, dumps({k: [r[k] for r in series] for k in keys}))
    return csv, js



class Output:
    """Mixin of :class:`fegran.evolve.runner.Runner`: snapshots, the series record and the output cadence."""

    def _open_xdmf(self, rebuild: bool):
        if self.out is None:
            return
        self._nt_out = dolfinx.fem.Function(self.evo.V0, name="density")
        self._T_out = dolfinx.fem.Function(self.evo.V0, name="temperature")
        self._xdmf = dolfinx.io.XDMFFile(self.comm, str(self.out / "density.xdmf"), "w")
        self._xdmf.write_mesh(self.evo.msh)
        if self.vtk:            # the same snapshots as a .pvd series (fegran.base.io.VTKSeries), rebuilt like the XDMF
            from fegran.base.io import VTKSeries
            self._vtk = VTKSeries(self.out / "density.pvd", self.comm, pieces_dir=self.out / "vtk")
        else:
            from fegran.base.io import remove_vtk_series
            remove_vtk_series(self.out / "density.pvd", self.comm, pieces_dir=self.out / "vtk")
        if rebuild:             # resume: rewrite the time series from the saved snapshot dofs
            for s in self.snapshots:
                z = np.load(self.out / "snapshots" / f"snap_{s['index']:05d}_r{self.comm.rank}.npz")
                self._write_xdmf(z["u"], s["t"])

    def _write_xdmf(self, u_arr: np.ndarray, t: float):
        e = self.evo
        nt = u_arr[e.map_n]
        self._nt_out.x.array[:] = nt
        self._T_out.x.array[:] = np.exp(u_arr[e.map_p]) * e.crs.t(1.0 / nt)
        compat.xdmf_write_function(self._xdmf, self._nt_out, t)
        compat.xdmf_write_function(self._xdmf, self._T_out, t)
        if self._vtk is not None:
            self._vtk.write([self._nt_out, self._T_out], t)

    def snapshot(self, diag: dict) -> None:
        if self.out is None:
            return
        d = self._subdir("snapshots")
        idx = len(self.snapshots)
        with atomic_path(d / f"snap_{idx:05d}_r{self.comm.rank}.npz") as tmp:
            np.savez(tmp, u=self.evo.u_n.x.array)
        rec = {"index": idx, "step": self.step_no, "t": self.t, "Yc": diag["Yc"],
               "n_clusters": diag["n_clusters"], "z_min": diag["z_min"]}
        self._write_xdmf(self.evo.u_n.x.array, self.t)
        if self.on_snapshot is not None:
            png = self.on_snapshot(self, rec)
            if png:
                rec["png"] = str(png)
        self.snapshots.append(rec)

    def _record(self, dt: float, its: int, rate: float) -> dict:
        dg = self.evo.diagnostics(self.prominence)
        drift = abs(dg["mass"] - self.mass0) / self.mass0
        self.max_drift = max(self.max_drift, drift)
        row = {"step": self.step_no, "t": self.t, "dt": dt, "Yc": dg["Yc"], "n_clusters": dg["n_clusters"],
               "z_min": dg["z_min"], "mass": dg["mass"], "rate": rate, "newton_its": its}
        if "mode_amplitude" in dg:          # runs started on one lateral mode (init_mode)
            row["mode_amplitude"] = dg["mode_amplitude"]
        self.series.append(row)
        return dg


    def _output_cadence(self, dg: dict) -> None:
        """After an accepted step: a snapshot every ``snapshot_every`` steps, a checkpoint every ``checkpoint_every``."""
        if self.snapshot_every and self.step_no % self.snapshot_every == 0:
            self.snapshot(dg)
        if self.checkpoint_every and self.step_no % self.checkpoint_every == 0:
            self.checkpoint()
