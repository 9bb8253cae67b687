"""femdem macro scale: finite-strain total-Lagrangian plane-strain FE driver.

Subpackages: :mod:`femdem_macro.fe` (FE machinery and the driver), :mod:`femdem_macro.materials`
(the batched material interface and analytic materials).
"""
__version__ = "0.1.0"
