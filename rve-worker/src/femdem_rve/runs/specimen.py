"""A bounded-specimen DEM scene (``loading.type = "uniaxial-platen"``, paper §4).

``run_specimen_scene`` (the scene runner registered for ``uniaxial-platen`` under
``femdem.scene_runners``) prepares the specimen, drives the platen and writes ``results.json``
(curve: platen stress [Pa] against platen strain [-], compression positive), figures
(stress-strain, broken bonds: :mod:`femdem_rve.runs.figures`) and VTK of discs and contacts
(bonds, with their state).

A specimen is always driven in physical time at the platen velocity (no relaxation between
increments, ``physics.dynamic``'s meaning); quasi-static behaviour is obtained by a slow enough
velocity, not by relaxation.  ``physics.local_damping`` adds Cundall damping if asked for.
``physics.contact_moments`` (``material.contact.rolling_stiffness`` β, ``rolling_limit`` η) adds the
periodic cell's rolling resistance to the bonds and contacts (off in the concrete scenes).
``loading.control = "lateral"`` drives the platen by a servo on the lateral strain instead
(``femdem_rve.specimen.run_uniaxial``; the curve then also holds the lateral strain and platen speed).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.paraview import PvdSeries
from femdem_protocol.run_files import write_json_atomic
from femdem_protocol.runs import RunCancelled
from femdem_protocol.scene import DemScene
from femdem_protocol.scene.specimen import UniaxialPlatenLoading

from ..from_scene import params_from_scene, sieve_from_scene
from ..specimen import (
    broken_bond_orientation,
    broken_by,
    dog_bone_polygon,
    failure_step,
    prepare_specimen,
    run_uniaxial,
    square_polygon,
)
from ..specimen.geometry import width_at
from .figures import plot_curves, plot_fracture
from .vtk import write_specimen_vtk

__all__ = ["specimen_from_scene", "run_specimen_scene", "curve_summary", "crack_at_failure"]


def _platen_loading(scene: DemScene) -> UniaxialPlatenLoading:
    """The scene's loading, which must be a uniaxial-platen one (TypeError otherwise)."""
    if not isinstance(scene.loading, UniaxialPlatenLoading):
        raise TypeError(f"a specimen scene has a uniaxial-platen loading, not {scene.loading.type!r}")
    return scene.loading


def specimen_from_scene(scene: DemScene, seed_offset: int = 0):
    """Prepared :class:`femdem_rve.specimen.Specimen` of a uniaxial-platen scene."""
    sp = _platen_loading(scene).specimen
    if sp.shape == "square":
        poly, w = square_polygon(sp.side), sp.side
    elif sp.shape == "dog-bone":
        poly = dog_bone_polygon(sp.height, sp.width, sp.neck_width, sp.end_height, sp.taper_height)
        w = sp.neck_width
    else:
        poly = np.asarray(sp.points, float)
        ys = np.linspace(poly[:, 1].min(), poly[:, 1].max(), 203)[1:-1]
        w = min(width_at(poly, y) for y in ys)
    mat = scene.material
    return prepare_specimen(
        poly,
        mat.d_min,
        mat.d_max,
        sp.area_fraction,
        sp.interaction_factor,
        mat.seed + seed_offset,
        sp.loaded_width or w,
        sieve_from_scene(mat),
        packing=sp.packing,
    )


def curve_summary(strain: np.ndarray, stress: np.ndarray, kinetic: np.ndarray, tension: bool) -> dict:
    """Peak stress [Pa] (positive magnitude), strain at peak [-] (magnitude), finiteness and
    the ratio of the final to the maximum kinetic energy."""
    s = -stress if tension else stress
    e = -strain if tension else strain
    i = int(np.argmax(s)) if len(s) else 0
    return {
        "peak_stress": float(s[i]) if len(s) else 0.0,
        "strain_at_peak": float(e[i]) if len(s) else 0.0,
        "final_stress": float(s[-1]) if len(s) else 0.0,
        "finite": bool(np.all(np.isfinite(stress))),
        "kinetic_max": float(np.max(kinetic)) if len(kinetic) else 0.0,
    }


def crack_at_failure(spec, res) -> tuple[int, np.ndarray, dict]:
    """The failure of a uniaxial run ``res`` on the specimen ``spec``: the DEM step at failure
    (:func:`femdem_rve.specimen.failure_step`: the stress fell below 0.8 of the peak after it), the
    (nb,) bool mask of the bonds broken by then, and their orientation
    (:func:`femdem_rve.specimen.broken_bond_orientation`: mean n_x² [-], count)."""
    k_fail = failure_step(res)
    at_fail = broken_by(res, k_fail)
    return k_fail, at_fail, broken_bond_orientation(spec.x, res.bonds, at_fail)


def _progress(on_event: Callable | None, cancel: threading.Event | None) -> Callable[[float, float], None]:
    """``run_uniaxial``'s progress callback: a ``progress`` event (fraction [-], stress [Pa]) and the
    cancel check (:class:`RunCancelled`)."""

    def progress(frac, s):
        if on_event:
            on_event({"type": "progress", "fraction": float(frac), "stress": float(s)})
        if cancel is not None and cancel.is_set():
            raise RunCancelled("cancelled")

    return progress


def _run_platens(scene: DemScene, spec, params, progress: Callable[[float, float], None]):
    """:func:`femdem_rve.specimen.run_uniaxial` with the scene's loading."""
    ld = _platen_loading(scene)
    return run_uniaxial(
        spec,
        params,
        mode=ld.mode,
        velocity=ld.velocity,
        final_strain=ld.final_strain,
        grip=ld.grip,
        clamp_depth=ld.clamp_depth,
        wall_friction_deg=ld.platen_friction_deg,
        mass_scale=ld.mass_scale,
        n_records=ld.records,
        stop_fraction=ld.stop_fraction or None,
        snapshots=ld.vtk_frames if scene.output.vtk else 0,
        progress=progress,
        stress_scale=ld.stress_scale,
        softening=scene.material.contact.softening_ratio,
        control=ld.control,
        lateral_rate=ld.lateral_rate,
        lateral_band=ld.lateral_band,
        lateral_tolerance=ld.lateral_tolerance,
        retract_velocity=ld.retract_velocity,
    )


def _results_curve(res) -> dict[str, list]:
    """The curve of ``results.json``: platen strain [-], stress [Pa], kinetic energy [J/m], broken
    bonds per record, and with lateral control the lateral strain [-] and platen velocity [m/s]."""
    return {
        "strain": res.strain.tolist(),
        "stress": res.stress.tolist(),
        "kinetic_energy": res.kinetic.tolist(),
        "broken": res.broken.tolist(),
        **(
            {}
            if res.lateral_strain is None
            else {"lateral_strain": res.lateral_strain.tolist(), "platen_velocity": res.platen_velocity.tolist()}
        ),
    }


def _write_figures(
    scene: DemScene, spec, res, at_fail, orient: dict, peak_stress: float, tension: bool, figs: Path
) -> list[str]:
    """The stress-strain figure and the fracture map (bonds broken at failure) of the run."""
    return [
        str(
            plot_curves(
                [(scene.name, res.strain, res.stress)],
                figs / "stress-strain.png",
                f"{scene.name}: peak {peak_stress / 1e6:.2f} MPa",
                tension,
            )
        ),
        str(
            plot_fracture(
                spec.x,
                res.radius,
                res.bonds,
                at_fail,
                spec.poly,
                figs / "fracture.png",
                f"{scene.name}: {orient['count']} bonds broken at failure (stress 0.8 peak "
                f"post-peak), <n_x²> = {orient['nx2_broken']:.2f}",
            )
        ),
    ]


def _write_vtk_frames(pv: Path, spec, res) -> list[str]:
    """Discs and bonds of the prepared specimen, of the run's snapshots and of its end as VTU series
    (time = DEM step × dt [s]); the bonds' normal force only in the last frame."""
    series = (PvdSeries(pv / "discs.pvd"), PvdSeries(pv / "contacts.pvd"))
    frames = [({"x": spec.x, "alive": np.ones(len(spec.bonds), bool), "step": 0})] + res.snapshots
    frames.append({"x": res.x, "alive": res.alive, "step": res.steps})
    for k, fr in enumerate(frames):
        d, c = write_specimen_vtk(
            pv,
            f"{k:04d}",
            fr["x"],
            spec.radius,
            None,
            spec.bonds,
            fr["alive"],
            res.bond_fn if k == len(frames) - 1 else np.zeros(len(spec.bonds)),
        )
        series[0].add(fr["step"] * res.dt, d)
        series[1].add(fr["step"] * res.dt, c)
    return [str(series[0].path), str(series[1].path)]


def run_specimen_scene(
    scene: DemScene,
    out_dir: Path,
    *,
    on_event: Callable | None = None,
    cancel: threading.Event | None = None,
    base_dir: Path | None = None,
) -> dict[str, Any]:
    """Run a uniaxial-platen scene; returns the summary (also written in ``results.json``)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ld = _platen_loading(scene)
    params = params_from_scene(scene)
    t0 = time.perf_counter()
    spec = specimen_from_scene(scene)
    if on_event:
        on_event({"type": "log", "message": f"specimen: {spec.info['n']} discs, {spec.info['bonds']} bonds"})
    res = _run_platens(scene, spec, params, _progress(on_event, cancel))
    tension = ld.mode == "tension"
    summ = curve_summary(res.strain, res.stress, res.kinetic, tension)
    k_fail, at_fail, orient = crack_at_failure(spec, res)
    orient["at_step"] = k_fail
    summary = {
        "kind": "dem",
        "name": scene.name,
        "completed": True,
        "mode": ld.mode,
        "specimen": spec.info,
        "stress_scale": ld.stress_scale,
        "softening_ratio": scene.material.contact.softening_ratio,
        "contact_moments": (
            {"rolling_stiffness": params.rolling_beta, "rolling_limit": params.rolling_eta} if params.moments else None
        ),
        "control": ld.control,
        "dt": res.dt,
        "dem_steps": res.steps,
        "core_seconds": time.perf_counter() - t0,
        "broken_bonds": int((~res.alive).sum()),
        "broken_in_tension": int((res.break_mode == 1).sum()),
        "broken_in_shear": int((res.break_mode == 2).sum()),
        "crack_orientation": orient,
        **summ,
    }
    if res.bond_kappa is not None:
        summary["damaged_intact_bonds"] = int(((res.bond_kappa > 1.0) & res.alive).sum())
    doc = {
        "format": "femdem-results/1",
        "kind": "dem",
        "name": scene.name,
        "curve": _results_curve(res),
        "steps": [],
        "summary": summary,
    }
    write_json_atomic(out_dir / "results.json", doc)
    if scene.output.figures:
        summary["figures"] = _write_figures(
            scene, spec, res, at_fail, orient, summ["peak_stress"], tension, out_dir / "figures"
        )
    if scene.output.vtk:
        summary["paraview"] = _write_vtk_frames(out_dir / "paraview", spec, res)
    write_json_atomic(out_dir / "results.json", doc)
    return summary
