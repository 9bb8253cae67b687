"""Bounded DEM specimens (paper §4): a disc packing inside a polygon, loaded by rigid platens.

The discs are the aggregate and the cohesive bonds represent the mortar (as in the paper's YADE
model). Bond-force convention (femdem's, see ``femdem_rve.params``): per metre of thickness,
``F_s,max = cohesion · 2·min(R1, R2) · 1 m`` and ``F_n,min = tensile_strength · 2·min(R1, R2) · 1 m``;
``k_n = E·2R1R2/(R1+R2)``, ``k_s = ks_kn·k_n``; disc–platen ``k_n = E·2R``. Stress on a platen =
force per metre thickness / loaded width [Pa], strain = platen displacement / specimen height [-],
both compression positive.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .fields import SceneModel, interval

__all__ = ["Specimen", "UniaxialPlatenLoading"]


class Specimen(SceneModel):
    """Shape and preparation of the specimen: discs placed by random sequential addition, then bonded."""

    shape: Literal["square", "dog-bone", "polygon"] = Field(
        "square",
        description="'square': side×side; 'dog-bone': straight end parts (width, end_height) joined by straight "
        "tapers (taper_height) to a straight neck of width neck_width; 'polygon': the given 'points'.",
    )
    side: Annotated[float, interval(0, None, lo_open=True, description="Side of the square specimen [m].")] = 0.10
    height: Annotated[float, interval(0, None, lo_open=True, description="Height of the dog-bone [m].")] = 0.15
    width: Annotated[float, interval(0, None, lo_open=True, description="Width of the dog-bone end parts [m].")] = 0.10
    neck_width: Annotated[float, interval(0, None, lo_open=True, description="Width of the dog-bone mid-part [m].")] = (
        0.06
    )
    end_height: Annotated[
        float, interval(0, None, lo_open=True, description="Height of each straight dog-bone end part [m].")
    ] = 0.03
    taper_height: Annotated[
        float, interval(0, None, lo_open=True, description="Height of each dog-bone taper [m].")
    ] = 0.025
    points: list[tuple[float, float]] | None = Field(
        None, description="For shape='polygon': counter-clockwise corners [[x (m), y (m)], ...]; loaded in y."
    )
    loaded_width: (
        Annotated[
            float,
            interval(
                0,
                None,
                lo_open=True,
                description="Cross-section width used for the stress [m]; "
                "default: side (square), neck_width (dog-bone), the narrowest width (polygon).",
            ),
        ]
        | None
    ) = None
    packing: Literal["dense", "rsa"] = Field(
        "dense",
        description="'dense': discs placed by random sequential addition at area_fraction with diameters scaled "
        "down, then grown by a common factor to jamming (frictionless DEM inside the outline), so the final "
        "diameters span about d_min-d_max and the discs touch; 'rsa': random sequential addition only (loose, "
        "no contacts; needs a large interaction_factor).",
    )
    area_fraction: Annotated[
        float,
        interval(
            0.05,
            0.8,
            description="Disc area fraction of the random sequential addition [-] "
            "(the final fraction for packing='rsa'; the starting one for 'dense').",
        ),
    ] = 0.55
    interaction_factor: Annotated[
        float,
        interval(
            1,
            3,
            description="Pairs with centre distance < factor·(R1+R2) are bonded at "
            "preparation, with that distance as the bond's equilibrium length [-] "
            "(YADE's interactionDetectionFactor).",
        ),
    ] = 1.5

    @model_validator(mode="after")
    def _shape(self) -> Specimen:
        if self.shape == "polygon":
            if not self.points or len(self.points) < 3:
                raise ValueError("points: shape='polygon' needs at least three [x, y] corners")
        elif self.points is not None:
            raise ValueError(f"points: only used with shape='polygon', got shape='{self.shape}'")
        if self.shape == "dog-bone":
            if self.neck_width > self.width:
                raise ValueError("neck_width: must not exceed width")
            if 2.0 * (self.end_height + self.taper_height) >= self.height:
                raise ValueError("end_height: 2·(end_height + taper_height) must be below height")
        return self


class UniaxialPlatenLoading(SceneModel):
    """Uniaxial compression or tension of a bounded specimen between rigid platens, velocity-controlled."""

    type: Literal["uniaxial-platen"] = "uniaxial-platen"
    mode: Literal["compression", "tension"] = Field("compression", description="Platens approach or separate.")
    specimen: Specimen = Specimen()
    velocity: Annotated[
        float, interval(0, 10, lo_open=True, description="Speed of the top platen [m/s] (bottom fixed).")
    ] = 0.025
    final_strain: Annotated[
        float, interval(0, 0.2, lo_open=True, description="Platen displacement / height at the end [-].")
    ] = 0.005
    grip: Literal["wall", "clamp", "clamp-slide"] | None = Field(
        None,
        description="'wall': frictional rigid platen (contacts only, unbonded); 'clamp': discs within clamp_depth of "
        "an end move with the platen (glued); 'clamp-slide': glued in y, free to slide in x (lubricated platen). "
        "Default: clamp-slide in compression, clamp in tension.",
    )
    clamp_depth: Annotated[
        float, interval(0, None, lo_open=True, description="Depth of the clamped end layers [m].")
    ] = 0.015
    platen_friction_deg: (
        Annotated[
            float,
            interval(
                0,
                90,
                hi_open=True,
                description="Friction angle of a 'wall' platen [deg]; default: the contact's friction angle.",
            ),
        ]
        | None
    ) = None
    stress_scale: Annotated[
        float,
        interval(
            0,
            None,
            lo_open=True,
            description="Common factor on the contact modulus, the bond "
            "strengths and the density [-]: the motion is unchanged and every stress is multiplied "
            "by it (a units convention for the bond forces, see docs/validation.md).",
        ),
    ] = 1.0
    mass_scale: Annotated[
        float,
        interval(
            1,
            None,
            description="Factor on all masses [-] (time step × √factor); in the dynamic "
            "mode equivalent to velocity × √factor with true masses.",
        ),
    ] = 1.0
    stop_fraction: Annotated[
        float,
        interval(
            0,
            1,
            description="Stop after the peak once the stress fell below this fraction of it [-]; "
            "0 runs to final_strain.",
        ),
    ] = 0.2
    records: int = Field(400, ge=10, description="Points recorded on the curve [-].")
    vtk_frames: int = Field(5, ge=0, description="Intermediate VTK frames written [-].")
    control: Literal["velocity", "lateral"] = Field(
        "velocity",
        description="'velocity': the top platen at 'velocity'; 'lateral' (compression only): a servo "
        "sets the platen speed so that the specimen's lateral strain (mean x of the free discs within "
        "lateral_band of each lateral edge) grows at lateral_rate, the speed clipped to [-retract_velocity, "
        "velocity]; the run lasts until the target lateral strain reaches final_strain.",
    )
    lateral_rate: (
        Annotated[
            float,
            interval(0, None, lo_open=True, description="Target lateral strain rate of control = 'lateral' [1/s]."),
        ]
        | None
    ) = None
    lateral_tolerance: Annotated[
        float,
        interval(
            0,
            None,
            lo_open=True,
            description="Lateral strain error at which the servo's forward speed saturates at 'velocity' [-].",
        ),
    ] = 1e-4
    lateral_band: Annotated[
        float, interval(0, None, lo_open=True, description="Depth of the lateral gauge bands [m].")
    ] = 0.02
    retract_velocity: (
        Annotated[
            float,
            interval(
                0,
                None,
                lo_open=True,
                description="Largest backward platen speed of the servo [m/s]; default: velocity.",
            ),
        ]
        | None
    ) = None

    @model_validator(mode="after")
    def _lateral_control(self):
        if self.control == "lateral":
            if self.mode != "compression":
                raise ValueError("control: 'lateral' is implemented for mode = 'compression' only")
            if self.lateral_rate is None:
                raise ValueError("lateral_rate: required with control = 'lateral'")
        return self
