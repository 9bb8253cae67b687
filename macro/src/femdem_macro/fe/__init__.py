"""Finite-strain total-Lagrangian plane-strain FE: elements, mesh, assembly, Newton, stepping."""

from .acoustic import acoustic_minimum, acoustic_tensor, det_acoustic, det_q_coefficients
from .assembly import Assembler
from .boundary import (
    BodyForce,
    DirichletPartition,
    DisplacementBC,
    PointLoad,
    Pressure,
    Program,
    Traction,
    fixed,
    roller,
)
from .checkpoint import Checkpoint
from .dead_loads import DeadLoads
from .element_quad import ElementLine2, ElementLine3, ElementQuad4, ElementQuad8, element_by_name
from .element_triangle import ElementTriangle3, ElementTriangle6
from .kinematics import GaussGeometry, deformation_gradient
from .loads import PressureLoads
from .mesh import Mesh, quad4_to_quad8, quarter_annulus, read_mesh, rectangle, split_quads, triangle3_to_triangle6
from .newton import NewtonSettings, StepOutcome, newton_step
from .problem import Problem, run
from .quadrature import Quadrature, gauss_line, gauss_square, gauss_triangle
from .results import Results, StepRecord
from .specimens import biaxial_quarter, three_point_bending
from .stepping import SteppingSettings, StopReport, load_steps
from .system import DiscreteSystem, Timer

__all__ = [
    "acoustic_minimum",
    "acoustic_tensor",
    "det_acoustic",
    "det_q_coefficients",
    "Assembler",
    "DirichletPartition",
    "DisplacementBC",
    "Pressure",
    "Traction",
    "PointLoad",
    "BodyForce",
    "DeadLoads",
    "Program",
    "fixed",
    "roller",
    "ElementLine2",
    "ElementLine3",
    "ElementQuad4",
    "ElementQuad8",
    "ElementTriangle3",
    "ElementTriangle6",
    "element_by_name",
    "GaussGeometry",
    "deformation_gradient",
    "PressureLoads",
    "Mesh",
    "quad4_to_quad8",
    "quarter_annulus",
    "read_mesh",
    "rectangle",
    "split_quads",
    "triangle3_to_triangle6",
    "NewtonSettings",
    "StepOutcome",
    "newton_step",
    "Checkpoint",
    "Problem",
    "run",
    "Quadrature",
    "gauss_line",
    "gauss_square",
    "gauss_triangle",
    "Results",
    "StepRecord",
    "biaxial_quarter",
    "three_point_bending",
    "SteppingSettings",
    "StopReport",
    "load_steps",
    "DiscreteSystem",
    "Timer",
]
