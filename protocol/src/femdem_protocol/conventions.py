"""Units and sign conventions of the quantities femdem writes, one per quantity.

A two-scale ``results.json`` carries this map as ``conventions`` (quantity -> ``{"unit", "sign",
"definition"}``), so a reader need not guess a sign. The same names are used in the step records,
the Gauss-point VTU (``paraview/gauss-*.vtu``, ``macro-*.vtu``) and the REST fields and their CSV.
Where a sign could be read either way, the name says it (``volumetric_strain_contraction_positive``
in the VTU); the curves keep their short names (``volumetric_strain``, ``axial_strain``), with the
sign given here and in :mod:`femdem_protocol.stress_measures`.
"""

from __future__ import annotations

from .micro import MICRO_FIELDS, MICRO_PREFIX

__all__ = ["RESULT_CONVENTIONS"]


def _c(unit: str, sign: str, definition: str) -> dict[str, str]:
    return {"unit": unit, "sign": sign, "definition": definition}


#: quantity -> {"unit", "sign", "definition"}: ``curve.*`` the macro curve, ``gauss.*`` per Gauss point
RESULT_CONVENTIONS: dict[str, dict[str, str]] = {
    "curve.axial_strain": _c("-", "compression > 0", "-(F̄_yy - 1)"),
    "curve.volumetric_strain": _c("-", "contraction > 0", "1 - det F̄"),
    "curve.deviatoric_stress": _c("Pa", "σ1 - σ3 >= 0", "principal values of the average Cauchy stress"),
    "curve.mean_stress": _c("Pa", "compression > 0", "-tr σ̄ / 2"),
    "curve.stress_ratio": _c("-", "q / p, None for p <= 0", "deviatoric_stress / mean_stress"),
    "gauss.F": _c("-", "", "deformation gradient (n_gp, 2, 2), reference configuration of the mesh"),
    "gauss.P": _c("Pa", "tension > 0", "first Piola-Kirchhoff stress (n_gp, 2, 2)"),
    "gauss.sigma": _c("Pa", "tension > 0", "Cauchy stress (n_gp, 2, 2)"),
    "gauss.volumetric_strain_contraction_positive": _c("-", "contraction > 0", "1 - det F (VTU only)"),
    "gauss.X": _c("m", "", "reference coordinates (n_gp, 2) of the Gauss points: mesh.gauss_points"),
    **{
        f"gauss.{MICRO_PREFIX}{name}": _c(unit, "", definition + (" (n_gp, 2, 2)" if shape else " (n_gp,)"))
        for name, (shape, unit, definition) in MICRO_FIELDS.items()
    },
}
