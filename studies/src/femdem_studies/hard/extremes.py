"""Case 9: extreme but valid materials.

Each variant is a DEM scene (``scenes/biaxial-dem.toml`` with a small RVE, then one extreme
setting): friction 0 and 89°, ``ks_kn = 0``, size ratio 32:1 (uniform by number, 120 grains; and
the Fuller curve with 30 grains, whose cell is too small for the largest disc), 1:1 (crystallising),
20 grains.
It is validated by the scene schema, prepared (isotropic compaction to p0) and compressed by three
increments ``ΔF = diag(+0.5e-3, -1e-3)``, in a forked child process with a wall-time limit.
Outcomes: ``ran`` (every number finite), ``refused`` (a SceneError/ValueError with its message)
— both fine — or ``timeout``, ``crash``, ``nan``: failures.
"""

from __future__ import annotations

import copy
import multiprocessing as mp
import time
import tomllib
import traceback
from pathlib import Path

import numpy as np

from femdem_protocol.scene import SceneError, parse_scene
from femdem_rve.from_scene import params_from_scene, prepare_from_scene
from femdem_rve.job import run_increment

from .common import all_finite, result

__all__ = ["VARIANTS", "run_variant", "case_extremes"]

BASE = {"n_grains": 40, "d_min": 1.0e-3, "d_max": 2.0e-3}
VARIANTS = {  # name: overrides of material (dotted keys)
    "friction-0": {"contact.friction_deg": 0.0},
    "friction-89": {"contact.friction_deg": 89.0},
    "ks-0": {"contact.ks_kn": 0.0},
    "size-ratio-32": {"d_min": 0.5e-3, "d_max": 16.0e-3, "n_grains": 120},
    "size-ratio-32-fuller": {"d_min": 0.5e-3, "d_max": 16.0e-3, "n_grains": 30, "sieve.curve": "fuller"},
    "size-ratio-1": {"d_min": 1.0e-3, "d_max": 1.0e-3},
    "grains-20": {"n_grains": 20},
}


def _scene_dict(overrides: dict) -> dict:
    root = Path(__file__).resolve().parents[4]
    d = tomllib.loads((root / "scenes" / "biaxial-dem.toml").read_text())
    d = copy.deepcopy(d)
    mat = d["material"]
    mat.update(BASE)
    mat["sieve"] = {"curve": "uniform"}
    for key, val in overrides.items():
        node = mat  # dotted keys below material, e.g. contact.friction_deg
        *head, last = key.split(".")
        for h in head:
            node = node.setdefault(h, {})
        node[last] = val
    d.setdefault("solver", {}).setdefault("dem", {})["max_steps"] = 20_000
    return d


def run_variant(overrides: dict) -> dict:
    """Validate, prepare and load one variant in this process; returns its outcome dict."""

    t0 = time.perf_counter()
    try:
        scene = parse_scene(_scene_dict(overrides))
        params = params_from_scene(scene)
        state, prov = prepare_from_scene(scene)
    except (SceneError, ValueError) as exc:
        return {"status": "refused", "reason": f"{type(exc).__name__}: {exc}", "wall_s": time.perf_counter() - t0}
    rows = []
    s = state
    for _ in range(3):
        s, r = run_increment(s, np.diag([0.5e-3, -1e-3]), params)
        rows.append(
            {
                "sigma": r.sigma.tolist(),
                "converged": r.converged,
                "steps": r.steps,
                "n_contacts": r.n_contacts,
                "unbalanced": r.unbalanced,
            }
        )
    finite = all_finite([[x["sigma"], x["unbalanced"]] for x in rows] + [s.s, s.u, s.omega, s.fn, s.fs])
    return {
        "status": "ran" if finite else "nan",
        "n_grains": prov["n_grains"],
        "prep_converged": prov["converged"],
        "p0_reached_Pa": prov["p0_reached"],
        "solid_fraction": prov["solid_fraction"],
        "increments": rows,
        "wall_s": time.perf_counter() - t0,
    }


def _child(conn, overrides):
    try:
        conn.send(run_variant(overrides))
    except BaseException:  # noqa: BLE001 - the parent reports it as a crash
        conn.send({"status": "crash", "reason": traceback.format_exc(limit=3)})
    conn.close()


def _run_with_timeout(overrides: dict, timeout_s: float) -> dict:
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, overrides), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    child.close()
    out = parent.recv() if parent.poll(timeout_s) else None
    proc.join(5.0 if out is not None else 0.0)
    if proc.is_alive():
        proc.kill()  # the child we started, by its handle
        proc.join()
    if out is None:
        return {
            "status": "timeout" if proc.exitcode in (None, -9) else "crash",
            "reason": f"no answer within {timeout_s:g} s (exit code {proc.exitcode})",
            "wall_s": time.perf_counter() - t0,
        }
    return out


def case_extremes(quick: bool = True) -> dict:
    """Case 9: every variant runs or is refused with a reason, within ``timeout_s``, never NaN
    (quick: the 32:1 uniform packing has 60 grains instead of 120)."""
    timeout_s = 60.0 if quick else 300.0
    t0 = time.perf_counter()
    variants = dict(VARIANTS)
    if quick:
        variants["size-ratio-32"] = {**VARIANTS["size-ratio-32"], "n_grains": 60}
    out = {name: _run_with_timeout(ov, timeout_s) for name, ov in variants.items()}
    # unbonded contacts: friction 0 (F_s,max = 0) and ks = 0 both give F_s = 0, the same run bit for bit
    f0, k0 = out["friction-0"], out["ks-0"]
    observed = {
        "friction-0 == ks-0 bit for bit": (
            f0["status"] == k0["status"] == "ran" and f0["increments"] == k0["increments"]
        )
    }
    margins = {
        name: {k: v for k, v in o.items() if k != "increments"}
        | ({"last_increment": o["increments"][-1]} if "increments" in o else {})
        for name, o in out.items()
    }
    margins["timeout_s"] = timeout_s
    margins["wall_s"] = time.perf_counter() - t0
    return result("extremes", observed, margins)
