"""Case 10: restart of a two-scale run with the RVE material, bit for bit.

A reduced ``scenes/demo-two-scale.toml`` (1 x 1 Q4 element, 4 Gauss points with their own RVE of
``n_grains`` discs, tolerance-stopped relaxation, the paper's forward-difference tangent, 4 load
steps; quick: 3) runs through :func:`femdem_macro.runner.execute` with ``workers=0`` (InProcessBackend)
uninterrupted, and again cancelled after step ``k`` and resumed (``resume=True``) from its
checkpoint and snapshot store.  The curves, the per-step Gauss-point P and the Newton residuals
must be equal bit for bit (floats compared through their JSON repr).
"""

from __future__ import annotations

import json
import tempfile
import threading
import time
import tomllib
from pathlib import Path

from femdem_macro.runner import execute
from femdem_protocol.runs import RunCancelled
from femdem_protocol.scene import parse_scene

from .common import all_finite, result

__all__ = ["scene_dict", "case_restart"]


def scene_dict(n_grains: int, n_steps: int = 4) -> dict:
    """The reduced two-scale scene (a plain dict for :func:`femdem_protocol.scene.parse_scene`)."""
    root = Path(__file__).resolve().parents[4]
    d = tomllib.loads((root / "scenes" / "demo-two-scale.toml").read_text(encoding="utf-8"))
    d["name"] = "hard-restart"
    d["material"].update(n_grains=n_grains, d_min=2e-3, d_max=4e-3)
    d["macro"]["element"] = "Q4"
    d["macro"]["mesh"].update(nx=1, ny=1)
    d["macro"]["material"] = {"model": "rve", "seeds": "per-gauss-point"}
    for bc in d["macro"]["displacements"]:
        if bc["face"] == "top":
            bc["uy"] = -0.001
    d["solver"]["dem"] = {"relaxation": "tolerance", "max_steps": 20_000}
    d["solver"]["macro"].update(tangent="forward", initial_increment=1.0 / n_steps, max_increment=1.0 / n_steps)
    d["output"] = {**d.get("output", {}), "figures": False, "vtk": False}
    return d


def _load(out: Path):
    doc = json.loads((out / "results.json").read_text())
    return doc["curve"], [s["gauss"]["P"] for s in doc["steps"]], [s.get("residuals") for s in doc["steps"]]


def case_restart(quick: bool = True) -> dict:
    """Case 10: stop after step 1 of 3 (full: 2 of 4), resume, compare with the uninterrupted run."""

    n, n_steps = (16, 3) if quick else (100, 4)
    k_stop = 1 if quick else 2
    scene = parse_scene(scene_dict(n, n_steps), source="hard restart")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="femdem-hard-restart-") as tmp:
        full, part = Path(tmp) / "full", Path(tmp) / "part"
        s_full = execute(scene, full, workers=0)
        cancel = threading.Event()

        def stop_at(ev):
            if ev.get("type") == "step" and ev.get("step") == k_stop:
                cancel.set()

        cancelled = False
        try:
            execute(scene, part, on_event=stop_at, cancel=cancel, workers=0)
        except RunCancelled:
            cancelled = True
        s_part = execute(scene, part, workers=0, resume=True)
        a, b = _load(full), _load(part)
    observed = {
        "full_run_completed": bool(s_full.get("completed")),
        "stopped_after_step_k": cancelled,
        "resumed_from_step_k": s_part.get("resumed_from_step") == k_stop,
        "same_number_of_steps": len(a[1]) == len(b[1]) >= n_steps,
        "curves_bit_identical": a[0] == b[0],
        "gauss_P_bit_identical": a[1] == b[1],
        "newton_residuals_bit_identical": a[2] == b[2] and all(r for r in a[2]),
        "no_nan_inf": all_finite([a[1], b[1]]),
    }
    margins = {
        "n_grains": n,
        "gauss_points": 4,
        "steps": len(a[1]),
        "stopped_after": k_stop,
        "resumed_from_step": s_part.get("resumed_from_step"),
        "wall_s": time.perf_counter() - t0,
    }
    return result("restart", observed, margins)
