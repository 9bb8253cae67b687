"""Which physical effects a scene simulates. An effect that is off is not simulated at all."""

from __future__ import annotations

from pydantic import Field

from .fields import SceneModel

__all__ = ["Physics"]


class Physics(SceneModel):
    """Switches for the optional effects of the DEM contact model and integrator."""

    bonds: bool = Field(False, description="Cohesive bonds with cohesion and tensile resistance that break.")
    contact_moments: bool = Field(False, description="Rolling resistance: a rolling spring with a Coulomb-type limit.")
    viscous_damping: bool = Field(
        True, description="Normal viscous damping (fraction of critical, damping.viscous_ratio)."
    )
    local_damping: bool = Field(False, description="Local non-viscous (Cundall) damping (damping.local).")
    dynamic: bool = Field(
        False,
        description="Physical loading rate: the RVE is not relaxed to equilibrium after each increment "
        "(for loading-rate studies).",
    )
