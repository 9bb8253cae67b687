"""From a validated scene (``femdem_protocol.scene``) to the DEM engine's inputs.

One place maps the scene's names onto :class:`DemParams` and :func:`prepare_rve`, so the
worker, the driver and the tests agree on what a scene means.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from .packing import prepare_rve
from .params import DemParams

__all__ = ["params_from_scene", "params_to_dict", "params_from_dict", "sieve_from_scene", "prepare_from_scene"]


def params_from_scene(scene) -> DemParams:
    """The DEM parameters of a scene (material contact law, damping, physics switches, DEM solver)."""
    m, ph, d = scene.material, scene.physics, scene.solver.dem
    c = m.contact
    return DemParams(
        E=c.E,
        kn=c.kn if c.stiffness == "constant" else None,
        ks_kn=c.ks_kn,
        friction_deg=c.friction_deg,
        cohesion_Pa=c.cohesion,
        tensile_Pa=c.tensile_strength,
        rolling_beta=c.rolling_stiffness,
        rolling_eta=c.rolling_limit,
        density=m.density,
        mass_model=m.mass_model,
        viscous_zeta=m.damping.viscous_ratio,
        local_alpha=m.damping.local,
        dt_safety=d.dt_safety,
        bonds=ph.bonds,
        moments=ph.contact_moments,
        viscous=ph.viscous_damping,
        local_damping=ph.local_damping,
        dynamic=ph.dynamic,
        tol_unbalanced=d.unbalanced_tol,
        tol_stress=d.stress_tol,
        max_steps=d.max_steps,
        fixed_steps=d.fixed_steps if d.relaxation == "fixed" else None,
        substeps=d.substeps,
        strain_per_step=d.strain_per_step,
        strain_rate=d.strain_rate,
    )


def params_to_dict(p: DemParams) -> dict[str, Any]:
    """Plain dict (msgpack-able) of the parameters, for a job header."""
    import dataclasses

    return dataclasses.asdict(p)


def params_from_dict(d: dict[str, Any]) -> DemParams:
    """Inverse of :func:`params_to_dict`; unknown keys are refused with their names."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(DemParams)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"params: unknown keys {unknown}")
    return DemParams(**d)


def sieve_from_scene(scene):
    """The sieve argument of :func:`prepare_rve`: None (Fuller 0.5), 'uniform', or (k, 2) points."""
    sv = scene.material.sieve
    m = scene.material
    if sv.curve == "uniform":
        return "uniform"
    if sv.curve == "table":
        return np.asarray(sv.points, dtype=float)
    d = np.geomspace(m.d_min, m.d_max, 65)
    a = sv.exponent
    return np.column_stack([d, (d ** a - m.d_min ** a) / (m.d_max ** a - m.d_min ** a)])


def _n_grains(scene) -> int:
    m = scene.material
    if m.n_grains is not None:
        return int(m.n_grains)
    # cell_size given: estimate the count from the mean disc area of the sieve curve at the packing fraction
    rng = np.random.default_rng(m.seed)
    from .sieve import sample_diameters

    d = sample_diameters(4000, m.d_min, m.d_max, sieve_from_scene(scene), rng,
                         mass_exponent=3.0 if m.mass_model == "sphere" else 2.0)
    mean_area = float(np.mean(np.pi * (0.5 * d) ** 2))
    return max(2, int(round(m.preparation.solid_fraction_initial * m.cell_size ** 2 / mean_area)))


def prepare_from_scene(scene, seed_offset: int = 0, base_dir: Path = Path(".")):
    """Prepare the scene's RVE (or read its packing file); returns (RveState, provenance dict)."""
    m = scene.material
    params = params_from_scene(scene)
    prep = m.preparation
    if prep.packing_file is not None:
        from .packing_file import read_packing

        path = Path(prep.packing_file)
        if not path.is_absolute():
            path = base_dir / path
        state = read_packing(path, params, p0=prep.p0, tol_p=prep.tolerance)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return state, {"packing_file": str(path), "packing_sha256": digest}
    seed = int(m.seed) + int(seed_offset)
    state = prepare_rve(_n_grains(scene), m.d_min, m.d_max, sieve_from_scene(scene), prep.solid_fraction_initial,
                        prep.p0, seed, params, tol_p=prep.tolerance, compaction_strain_per_step=prep.strain_rate)
    return state, {"seed": seed, "n_grains": int(state.n) if hasattr(state, "n") else len(state.radius),
                   "prep_converged": bool(state.extra.get("prep_converged", False)),
                   "prep_steps": int(state.extra.get("prep_steps", 0))}
