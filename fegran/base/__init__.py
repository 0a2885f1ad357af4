"""Layer 0, the base: leaves that import no physics and are usable from every layer.

* :mod:`~fegran.base.dolfinx_compat` -- every dolfinx call that differs between 0.5.2 and 0.9
* :mod:`~fegran.base.errors` -- ``ParameterError``, ``ConvergenceError``, ``Interrupted``
* :mod:`~fegran.base.atomic` -- the one atomic writer (``atomic_path``, ``write_text``, ``save_figure``)
* :mod:`~fegran.base.jsonutil` -- JSON of numpy values, the one JSON writer (``write_json_atomic``)
* :mod:`~fegran.base.petsc_options` -- the one PETSc-options convention (``Options``)
* :mod:`~fegran.base.mesh` -- graded meshes, driving-wall tags, the physical gradient
* :mod:`~fegran.base.clusters` -- the one cluster definition
* :mod:`~fegran.base.io` -- field io: XDMF, VTK, meshes

The package imports none of them itself (``import fegran.base.errors`` does
not load dolfinx); its public API is these modules.
"""

__all__ = ["atomic", "clusters", "dolfinx_compat", "errors", "io", "jsonutil", "mesh", "petsc_options"]
