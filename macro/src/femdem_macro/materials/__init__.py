"""Constitutive models for the macro solver, all behind one batched interface."""

from .base import Material, MaterialResponse, MaterialState, identity_F
from .damage import DamageStVenantKirchhoff
from .hyperelastic import ElasticBase, LinearElasticSmallStrain, NeoHookeCompressible, StVenantKirchhoff, lame
from .numerical_tangent import NumericalTangent, perturbation_directions

__all__ = [
    "Material",
    "MaterialResponse",
    "MaterialState",
    "identity_F",
    "ElasticBase",
    "LinearElasticSmallStrain",
    "NeoHookeCompressible",
    "StVenantKirchhoff",
    "DamageStVenantKirchhoff",
    "NumericalTangent",
    "perturbation_directions",
    "lame",
]
