"""Ready-made problems of the paper: biaxial compression (quarter specimen) and a notched beam
in three-point bending. Plain constructors in SI units for the scene layer to call.
"""

from __future__ import annotations

import numpy as np

from ..materials.base import Material
from .boundary import DisplacementBC, Pressure, Program
from .mesh import rectangle
from .newton import NewtonSettings
from .problem import Problem
from .stepping import SteppingSettings

__all__ = ["biaxial_quarter", "three_point_bending"]


def biaxial_quarter(
    material: Material,
    width: float,
    height: float,
    nx: int = 2,
    ny: int = 2,
    *,
    element: str = "quad8",
    sigma0: float = 0.0,
    axial_strain: float = 0.05,
    top: str = "smooth",
    quadrature_order: int | None = None,
    newton: NewtonSettings | None = None,
    stepping: SteppingSettings | None = None,
    acoustic: bool = True,
) -> Problem:
    """Biaxial compression with free dilatancy, upper-left quarter of a width × height specimen.

    The quarter is [0, width/2] × [0, height/2]: symmetry rollers on its right face (u_x = 0)
    and bottom face (u_y = 0); confining pressure ``sigma0`` (Pa, compression positive, dead load,
    constant from t = 0) on the left face; the top face moves down by axial_strain·height/2·t.
    ``top="smooth"`` prescribes only u_y there; ``"frictional"`` also fixes u_x (rough platen).
    Node sets for curves: "top" (reaction, displacement), "left" (lateral displacement).
    The default 2×2 Q8 elements with 2×2 Gauss points is the paper's 4-element mesh.
    """
    if top not in ("smooth", "frictional"):
        raise ValueError("top must be 'smooth' or 'frictional'")
    mesh = rectangle(0.5 * width, 0.5 * height, nx, ny, element)
    bcs = [
        DisplacementBC("right", 0, 0.0),
        DisplacementBC("bottom", 1, 0.0),
        DisplacementBC("top", 1, -axial_strain * 0.5 * height),
    ]
    if top == "frictional":
        bcs.append(DisplacementBC("top", 0, 0.0))
    pressures = [Pressure("left", sigma0, program=Program((0.0, 1.0), (1.0, 1.0)))] if sigma0 else []
    return Problem(
        mesh,
        material,
        bcs,
        pressures,
        quadrature_order=quadrature_order,
        newton=newton or NewtonSettings(),
        stepping=stepping or SteppingSettings(),
        acoustic=acoustic,
        axial_direction=1,
    )


def three_point_bending(
    material: Material,
    length: float,
    depth: float,
    nx: int,
    ny: int,
    *,
    notch: tuple[float, float] | None = None,
    deflection: float = 1e-4,
    element: str = "quad8",
    quadrature_order: int | None = None,
    newton: NewtonSettings | None = None,
    stepping: SteppingSettings | None = None,
    acoustic: bool = False,
) -> Problem:
    """Simply supported beam of span ``length`` (m), depth ``depth``, loaded at mid-span on top.

    Supports: bottom-left node u_x = u_y = 0, bottom-right node u_y = 0; the top node at
    mid-span moves down by ``deflection``·t (nx must be even). ``notch=(width, depth)`` cuts a bottom
    notch at mid-span (element columns must match it). Node sets: "load", "support_left",
    "support_right" (reaction at "load" = load–deflection curve).
    """
    if nx % 2:
        raise ValueError("nx must be even so that a node lies at mid-span")
    mesh = rectangle(length, depth, nx, ny, element, notch=notch)
    X = mesh.points
    tol = 1e-9 * length
    mesh.node_sets["support_left"] = np.flatnonzero((np.abs(X[:, 0]) < tol) & (np.abs(X[:, 1]) < tol))
    mesh.node_sets["support_right"] = np.flatnonzero((np.abs(X[:, 0] - length) < tol) & (np.abs(X[:, 1]) < tol))
    mesh.node_sets["load"] = np.flatnonzero((np.abs(X[:, 0] - 0.5 * length) < tol) & (np.abs(X[:, 1] - depth) < tol))
    bcs = [
        DisplacementBC("support_left", 0, 0.0),
        DisplacementBC("support_left", 1, 0.0),
        DisplacementBC("support_right", 1, 0.0),
        DisplacementBC("load", 1, -deflection),
    ]
    return Problem(
        mesh,
        material,
        bcs,
        quadrature_order=quadrature_order,
        newton=newton or NewtonSettings(),
        stepping=stepping or SteppingSettings(),
        acoustic=acoustic,
        axial_direction=0,
    )
