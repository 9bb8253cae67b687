"""The cases shared by the concrete studies: parameters, the prepared specimens and one uniaxial test.

Every concrete study (:mod:`femdem_studies.reproduce.concrete`, :mod:`.ensemble`, :mod:`.softening`,
:mod:`.damping`) runs :func:`uniaxial_case` on the specimens of :func:`prepared_specimen` with the
parameters :data:`BASE` and the bond sets :data:`COMP` / :data:`TENS`; the helpers on its results
(:func:`public_fields`, :func:`after_peak`) and the option parser :func:`parse_floats` live here too, so
that the studies import one module and not each other.  Stresses in Pa, lengths in m, velocities in m/s.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from femdem_protocol import progress
from femdem_rve.params import DemParams
from femdem_rve.runs.specimen import crack_at_failure, curve_summary
from femdem_rve.specimen import dog_bone_polygon, prepare_specimen, run_uniaxial, square_polygon

__all__ = [
    "BASE",
    "COMP",
    "TENS",
    "GAMMA",
    "STRESS_SCALE",
    "SIZE",
    "after_peak",
    "parse_floats",
    "prepared_specimen",
    "public_fields",
    "uniaxial_case",
]

BASE = dict(
    E=380e9,
    ks_kn=0.2,
    friction_deg=30.0,
    density=2600.0,
    viscous_zeta=0.2,
    dt_safety=0.2,
    bonds=True,
    viscous=True,
    dynamic=True,
)
COMP = dict(cohesion_Pa=2.5e6, tensile_Pa=1.25e6)
TENS = dict(cohesion_Pa=1.0e6, tensile_Pa=0.5e6)
GAMMA = 1.05  # bonds on the contacts of the dense packing (and gaps below 5 % of R1 + R2)
STRESS_SCALE = 7.2  # calibrated: compressive strength about 15 MPa (see docs/validation.md)
_SPECIMENS: dict = {}


def prepared_specimen(comp: bool, d_min: float, d_max: float, gamma: float, seed: int):
    """The specimen of a uniaxial test, prepared once per process and cached (the dense compaction is the
    costly part): the 10 x 10 cm square when ``comp`` (compression), else the dog-bone (tension), graded
    ``d_min`` to ``d_max`` [m], bonds on the contacts within ``gamma`` [-] of touching, packing ``seed``."""
    key = (comp, d_min, d_max, gamma, seed)
    if key not in _SPECIMENS:
        poly, width = (square_polygon(0.10), 0.10) if comp else (dog_bone_polygon(), 0.06)
        _SPECIMENS[key] = prepare_specimen(poly, d_min, d_max, 0.55, gamma, seed, width)
    return _SPECIMENS[key]


def uniaxial_case(
    mode: str,
    d_min: float,
    velocity: float = 0.025,
    seed: int = 1,
    gamma: float = GAMMA,
    d_max: float = 16e-3,
    keep: bool = False,
    stress_scale: float = STRESS_SCALE,
    softening: float | None = None,
    stop_fraction: float | None = 0.5,
    n_records: int | None = None,
    **overrides,
) -> dict:
    """One uniaxial test (square in compression, dog-bone in tension); returns the summary
    (peak [Pa], strain at peak [-], crack orientation, run time [s], the inertial number
    ``I = (v / H) d50 sqrt(rho / peak)`` [-] and the wave transits before the peak
    ``strain_at_peak sqrt(E_sec / rho) / v`` [-]) and, with ``keep``, the curve and the final
    arrays under ``"_res"`` / ``"_spec"``.  ``softening``: bond softening ratio (None: brittle bonds,
    :func:`femdem_rve.specimen.run_uniaxial`); ``stop_fraction``: stop once the stress fell below this
    fraction of the peak after it (None: run to the final strain); ``n_records``: curve records (None:
    ``run_uniaxial``'s default); ``overrides``: DemParams fields."""
    comp = mode == "compression"
    kw = {**BASE, **(COMP if comp else TENS), **overrides}
    params = DemParams(**kw)
    spec = prepared_specimen(comp, d_min, d_max, gamma, seed)
    t0 = time.perf_counter()
    res = run_uniaxial(
        spec,
        params,
        mode=mode,
        velocity=velocity,
        final_strain=0.01 if comp else 0.002,
        clamp_depth=0.015 if comp else 0.02,
        stop_fraction=stop_fraction,
        stress_scale=stress_scale,
        softening=softening,
        **({} if n_records is None else {"n_records": n_records}),
    )
    out = curve_summary(res.strain, res.stress, res.kinetic, not comp)
    _, at_fail, crack = crack_at_failure(spec, res)
    height = 0.10 if comp else 0.15
    rho = params.density * stress_scale
    pk, ep = max(out["peak_stress"], 1e-30), max(out["strain_at_peak"], 1e-30)
    out.update(
        mode=mode,
        d_min=d_min,
        d_max=d_max,
        velocity=velocity,
        seed=seed,
        gamma=gamma,
        softening=softening,
        stress_scale=stress_scale,
        n=spec.info["n"],
        bonds=spec.info["bonds"],
        d50_mass=spec.info["d50_mass"],
        d50_number=spec.info["d50_number"],
        specimen={
            k2: spec.info.get(k2)
            for k2 in (
                "area_fraction_final",
                "bond_coordination",
                "growth",
                "rattlers",
                "removed_unbonded",
                "d_min_final",
                "d_max_final",
                "prepare_s",
                "compaction_steps",
            )
        },
        inertial_number=velocity / height * spec.info["d50_mass"] * math.sqrt(rho / pk),
        transits_to_peak=ep * math.sqrt(pk / ep / rho) / velocity,
        steps=res.steps,
        dt=res.dt,
        run_s=time.perf_counter() - t0,
        crack=crack,
        params={
            k2: v
            for k2, v in dataclasses.asdict(params).items()
            if k2 in ("E", "ks_kn", "friction_deg", "cohesion_Pa", "tensile_Pa", "viscous_zeta")
        },
    )
    if keep:
        out["_res"], out["_spec"], out["_at_fail"] = res, spec, at_fail
    progress.advance(info=f"{mode}, d_min = {d_min * 1e3:g} mm, v = {velocity:g} m/s, seed {seed}", steps=res.steps)
    return out


SIZE = {"compression": (0.10, 0.10), "tension": (0.06, 0.15)}  # loaded width, height [m]


def public_fields(case: dict) -> dict:
    """``case`` without its private entries (keys starting with ``_``: the curve and arrays of
    ``uniaxial_case(keep=True)``), i.e. what a results file records."""
    return {k: v for k, v in case.items() if not k.startswith("_")}


def after_peak(res) -> dict:
    """Record-density-free measures of the post-peak of a :class:`femdem_rve.specimen.UniaxialResult`:
    ``branch_steps`` = steps from the peak to the first record below 0.3 of it (to the end when never),
    ``min_after_peak`` = the smallest stress after the peak / peak [-]."""
    i = int(np.argmax(res.stress))
    pk = res.stress[i]
    below = np.nonzero(res.stress[i:] < 0.3 * pk)[0]
    end = i + int(below[0]) if len(below) else len(res.stress) - 1
    return {"branch_steps": int(res.step[end] - res.step[i]), "min_after_peak": float(np.min(res.stress[i:]) / pk)}


def parse_floats(text: str, name: str) -> list[float]:
    """Numbers of a comma-separated option value ``text`` (``name`` is the option, for the message);
    raises ValueError on anything else."""
    try:
        return [float(q) for q in text.split(",")]
    except ValueError as e:
        raise ValueError(f"{name}: comma-separated numbers, got {text!r}") from e
