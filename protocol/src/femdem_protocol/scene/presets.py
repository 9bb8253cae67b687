"""Solver presets: named sets of the accuracy knobs, chosen from the measured Pareto front of
``femdem bench accuracy`` (``docs/accuracy.md`` gives each preset's measured error and cost).

``solver.preset = "fast" | "default" | "accurate"`` fills the fields below; a field the scene
sets explicitly overrides the preset's value. Without a preset every field keeps its schema
default. The presets set only problem-independent knobs (DEM relaxation and loading, tangent,
Newton tolerance); the load increments and the mesh stay the scene's own choice.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PRESETS", "PRESET_NAMES"]

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "fast": {
        "dem": {"relaxation": "fixed", "fixed_steps": 250, "strain_per_step": 3.0e-5},
        "macro": {
            "tangent": "contact-network",
            "modified_newton": False,
            "tolerance": 1.0e-2,
            "norm": "residual",
            "max_iterations": 12,
        },
    },
    "default": {
        "dem": {"relaxation": "fixed", "fixed_steps": 1000, "strain_per_step": 1.0e-5},
        "macro": {
            "tangent": "forward",
            "epsilon": 2.0e-5,
            "modified_newton": False,
            "tolerance": 1.0e-3,
            "norm": "residual",
            "max_iterations": 12,
        },
    },
    "accurate": {
        "dem": {"relaxation": "fixed", "fixed_steps": 4000, "strain_per_step": 2.0e-6, "dt_safety": 0.35},
        # Newton tolerance 1e-3, not tighter: 1e-4 is below the RVEs' noise floor from about 1 % axial strain
        # on (measured: the steps are cut to 0.01 % and the run crawls)
        "macro": {
            "tangent": "forward",
            "epsilon": 2.0e-5,
            "modified_newton": False,
            "tolerance": 1.0e-3,
            "norm": "residual",
            "max_iterations": 16,
        },
    },
}

PRESET_NAMES = tuple(PRESETS)
