"""Layer 6: figures (matplotlib on Agg canvases, pyvista off screen).

* :mod:`~fegran.figures.base` -- ``new_figure``, the marginal-stability and WNL curves
* :mod:`~fegran.figures.branch` -- the continuation's branch figure
* :mod:`~fegran.figures.states` -- the diagram with every branch and the states found by deflation
* :mod:`~fegran.figures.evolution` -- the time series of a run
* :mod:`~fegran.figures.fields` -- the one density picture (``density_png``)
* :mod:`~fegran.figures.selection` -- the cluster count against Delta (``selection_png``)
* :mod:`~fegran.figures.dispersion` -- sigma(k) and critical slowing down
"""
from fegran.figures.base import (crs_label, new_figure, marginal_curve_png, plot_wnl_curve, plot_bifurcation_curve)
from fegran.figures.branch import (branch_png)
from fegran.figures.states import (diagram_png)
from fegran.figures.evolution import (snapshot_title, snapshot_panel, series_png)
from fegran.figures.dispersion import (dispersion_png, sigma_D_png, slowing_down_png, tau_scan_png)
from fegran.figures.selection import (selection_png)
from fegran.figures.fields import (density_grid, render_field, density_figure, density_png, density_animation, movie_formats)

__all__ = ["crs_label", "new_figure", "marginal_curve_png", "plot_wnl_curve",
           "plot_bifurcation_curve", "branch_png", "diagram_png", "snapshot_title", "snapshot_panel", "series_png",
           "density_grid", "render_field", "density_figure", "density_png", "density_animation",
           "movie_formats", "dispersion_png", "sigma_D_png", "slowing_down_png", "selection_png", "tau_scan_png"]
