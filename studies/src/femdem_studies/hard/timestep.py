"""Case 8: the time step.

* a packing kicked with random velocities (20 % of its elastic energy) runs 1e5 steps at
  ``dt = dt_safety dt_crit`` with and without viscous damping (friction 89°: little sliding):
  no NaN, and the total energy (kinetic + elastic springs) stays bounded: it may not exceed its
  start by more than 2 % with damping, 25 % without (undamped frictionless packings gain energy
  slowly through contact onsets; a blow-up multiplies it by 1e6 or more). ``dt_crit`` is the
  Gershgorin bound of the contact network (``femdem_rve.integrate``), with the collision limit
  of an undamped assembly: every variant, 0.9 dt_crit included, must hold;
* above dt_crit the run is refused before any step: the scene schema refuses ``dt_safety > 1``
  (a SceneError naming the field), DemParams refuses it (ValueError), and the engine refuses an
  explicit ``params.dt > dt_crit`` (ValueError from ``check_dt``) without touching the state.
"""

from __future__ import annotations

import copy
import dataclasses
import time
import tomllib
from pathlib import Path

import numpy as np

from femdem_protocol.contact_scales import normal_stiffness
from femdem_protocol.scene import SceneError, parse_scene
from femdem_rve.engine import time_step
from femdem_rve.integrate import critical_dt_state
from femdem_rve.job import run_increment
from femdem_rve.params import DemParams

from .common import all_finite, base_params, result, tiny_packing

__all__ = ["case_timestep", "energy"]


def energy(state, params) -> dict:
    """Kinetic and elastic energies [J/m] of an RVE state (unbonded contacts).

    ``E_kin = sum (m |u|^2 + I omega^2) / 2``; ``E_el = sum kn delta^2 / 2 + fs^2 / 2 ks`` over the
    contacts, ``delta = max(Ri + Rj - d, 0)`` from the geometry (``kn`` constant or
    ``E 2 Ri Rj / (Ri + Rj)``).
    """
    r = state.radius
    e_kin = 0.5 * float(np.sum(state.mass * np.sum(state.u**2, axis=1)) + np.sum(state.inertia * state.omega**2))
    ri, rj = r[state.pi], r[state.pj]
    kn = np.full(ri.shape, float(params.kn)) if params.kn is not None else normal_stiffness(params.E, ri, rj)
    ks = params.ks_kn * kn
    ds = state.s[state.pj] - state.s[state.pi] + state.img
    d = np.linalg.norm(ds @ state.h.T, axis=1)
    delta = np.maximum(ri + rj - d, 0.0)  # geometric overlap: the stored fn may carry a dashpot
    e_n = 0.5 * float(np.sum(kn * delta**2))
    e_s = 0.5 * float(np.sum(np.where(ks > 0, state.fs**2 / np.where(ks > 0, ks, 1.0), 0.0)))
    return {"kinetic": e_kin, "elastic": e_n + e_s, "total": e_kin + e_n + e_s}


def _refusals() -> dict:
    """Messages of the three refusals of a step above dt_crit (None when not refused)."""

    out = {}
    root = Path(__file__).resolve().parents[4]
    scene = tomllib.loads((root / "scenes" / "biaxial-dem.toml").read_text())
    bad = copy.deepcopy(scene)
    bad.setdefault("solver", {}).setdefault("dem", {})["dt_safety"] = 1.5
    try:
        parse_scene(bad)
        out["schema"] = None
    except SceneError as exc:
        out["schema"] = str(exc)
    try:
        DemParams(dt_safety=1.5)
        out["params"] = None
    except ValueError as exc:
        out["params"] = str(exc)
    p = base_params(viscous=False)
    st = tiny_packing(20, p)
    before = st.s.copy()

    dtc = critical_dt_state(st, p)
    try:
        time_step(st, dataclasses.replace(p, dt=1.01 * dtc))
        out["engine"] = None
    except ValueError as exc:
        out["engine"] = str(exc)

    try:
        run_increment(st, np.zeros((2, 2)), dataclasses.replace(p, dt=1.5 * dtc, fixed_steps=10), mode="fixed")
        out["run_increment"] = None
    except ValueError as exc:
        out["run_increment"] = str(exc)
    out["state_untouched"] = bool(np.array_equal(before, st.s))
    return out


VARIANTS = {  # name: (viscous, ks_kn, dt_safety); their energy bounds are in tests/hard/criteria.py
    "viscous-0.5 (scene default)": (True, 0.5, 0.5),
    "viscous-0.9": (True, 0.5, 0.9),
    "undamped-ks0.5-0.9": (False, 0.5, 0.9),
    "undamped-ks0-0.3": (False, 0.0, 0.3),
    "undamped-ks0-0.9": (False, 0.0, 0.9),
}
# Before the network bound (dt_crit = min sqrt(m/kn)), "viscous-0.9" and "undamped-ks0-0.9" blew up.


def _run_variant(st0, viscous, ks_kn, dt_safety, total):
    p = base_params(dt_safety=dt_safety, viscous=viscous, local_damping=False, friction_deg=89.0, ks_kn=ks_kn)
    st = st0.copy()
    rng = np.random.default_rng(0)
    # kick: random velocities carrying 20 % of the elastic energy (a dynamic state, not a resting one)
    v = rng.normal(0.0, 1.0, st.u.shape)
    v *= np.sqrt(0.2 * energy(st, p)["elastic"] / (0.5 * np.sum(st.mass * np.sum(v**2, axis=1))))
    st.u[:] = v
    chunk = total // 20
    pc = dataclasses.replace(p, fixed_steps=chunk)
    e, s = [energy(st, p)["total"]], st
    ratios, dtcs = [], []
    with np.errstate(all="ignore"):
        for _ in range(total // chunk):
            dtc = critical_dt_state(s, p)  # each call takes the step of its start network
            s, r = run_increment(s, np.zeros((2, 2)), pc, mode="fixed")
            ratios.append(s.dt / dtc)
            dtcs.append(dtc)
            e.append(energy(s, p)["total"])
    e = np.array(e)
    ratios = np.array(ratios)
    return {
        "finite": all_finite([e, s.u, s.s, s.omega, r.sigma]),
        "E_max_over_E0": float(np.max(e) / e[0]),
        "E_end_over_E0": float(e[-1] / e[0]),
        "steps": int(s.step),
        "dt_over_dt_crit": float(ratios[np.argmax(np.abs(ratios - dt_safety))]),
        "dt_crit_range_s": [float(min(dtcs)), float(max(dtcs))],
    }


def case_timestep(quick: bool = True) -> dict:
    """Case 8: 1e5 steps (full: 3e5) on 40 discs (full: 100) per variant of :data:`VARIANTS`.

    ``margins["variants"]`` records each variant's energy (``E_max_over_E0``, ``finite``); the bounds
    they are judged by (all must be stable, 0.9 dt_crit included) are tests/hard/criteria.py's.
    """
    n, total = (40, 100_000) if quick else (100, 300_000)
    t0 = time.perf_counter()
    st0 = tiny_packing(n, base_params(friction_deg=89.0), friction_deg=0.0)
    runs = {}
    for name, (viscous, ks_kn, dt_safety) in VARIANTS.items():
        runs[name] = _run_variant(st0, viscous, ks_kn, dt_safety, total)
    ref = _refusals()
    observed = {
        "dt_is_dt_safety_dt_crit": all(abs(v["dt_over_dt_crit"] - VARIANTS[k][2]) < 1e-12 for k, v in runs.items()),
        "schema_refuses_dt_safety_over_1": ref["schema"] is not None and "dt_safety" in ref["schema"],
        "params_refuse_dt_safety_over_1": ref["params"] is not None and "dt_safety" in ref["params"],
        "engine_refuses_dt_over_dt_crit": ref["engine"] is not None and "dt_crit" in ref["engine"],
        "run_increment_refuses_before_running": ref["run_increment"] is not None and ref["state_untouched"],
    }
    margins = {"n_discs": n, "steps": total, "variants": runs, "refusals": ref, "wall_s": time.perf_counter() - t0}
    return result("timestep", observed, margins)
