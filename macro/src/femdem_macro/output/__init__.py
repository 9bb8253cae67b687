"""Macro fields people can look at in ParaView: the mesh and the Gauss points as VTU files.

The ``.pvd`` time series is :class:`femdem_protocol.paraview.PvdSeries`; discs and contacts of an
RVE are written by the DEM package (``femdem_rve.runs.vtk``).
"""

from .vtk_macro import write_gauss_vtu, write_macro_vtu

__all__ = ["write_macro_vtu", "write_gauss_vtu"]
