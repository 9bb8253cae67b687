"""Requested outputs of a run."""

from __future__ import annotations

from pydantic import Field

from .fields import PositiveInt, SceneModel

__all__ = ["Output"]


class Output(SceneModel):
    """What a run writes besides its results JSON."""

    every: PositiveInt = Field(1, description="Write fields every this many converged steps [-].")
    vtk: bool = Field(True, description="ParaView files: macro fields (VTU + PVD) and chosen RVEs' discs.")
    figures: bool = Field(True, description="PNG and PDF figures at the end of the run.")
    acoustic_tensor: bool = Field(True, description="Acoustic-tensor ellipticity check at every Gauss point.")
    rve_gauss_points: list[int] = Field(
        default_factory=lambda: [0], description="Gauss points whose discs and contacts are written [-]."
    )
