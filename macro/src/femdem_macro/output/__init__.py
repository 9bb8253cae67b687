"""Results people can look at: ParaView time series (VTU + PVD) and matplotlib figures."""

from .pvd import PvdSeries
from .vtk_dem import write_discs_vtu, write_contacts_vtu
from .vtk_macro import write_gauss_vtu, write_macro_vtu

__all__ = ["PvdSeries", "write_macro_vtu", "write_gauss_vtu", "write_discs_vtu", "write_contacts_vtu"]
