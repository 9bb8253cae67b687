"""femdem macro scale: finite-strain total-Lagrangian plane-strain FE driver.

Subpackages: :mod:`femdem_macro.fe` (FE machinery and the driver), :mod:`femdem_macro.materials`
(the batched material interface and analytic materials).
"""

from importlib.metadata import version as _version

__version__ = _version("femdem-macro")  # the repository's VERSION file, through the installed metadata
