"""From the measured runs of a case to its errors, scatter between seeds and Pareto fronts.

A run record (``bench_accuracy.measure``) holds ``curve``, ``cost`` and ``completed``; here every
run gets ``errors`` against the case's reference and ``knob_errors`` against its own knob's most
accurate setting (the other knobs at the base value), so that a knob's own effect is seen apart
from what the other knobs' base values cost. The primary error is the whole-curve relative L2
error of q(ε1) (``l2_rel``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .metrics import curve_errors, curve_features
from .pareto import pareto_front

__all__ = ["analyse_case", "PRIMARY", "COSTS"]

PRIMARY = "l2_rel"
COSTS = ("wall_s", "core_s")


def _ok(run: dict[str, Any] | None) -> bool:
    return bool(run) and bool(run.get("completed")) and bool(run.get("curve"))


def analyse_case(case: dict[str, Any]) -> dict[str, Any]:
    """Fill ``errors``, ``knob_errors``, ``features`` of every run and the case's ``pareto`` and
    ``scatter``; ``case`` is the JSON of one case (``runs``: list, ``reference``: run id or None).
    Returns ``case`` (changed in place)."""
    runs = {r["id"]: r for r in case["runs"]}
    ref_id = case.get("reference")
    if case.get("reference_is_finest"):
        knob = case["reference_is_finest"]
        cands = [r for r in case["runs"] if r["knob"] == knob and _ok(r)]
        ref_id = max(cands, key=lambda r: r["value"])["id"] if cands else None
        case["reference"] = ref_id
    ref = runs.get(ref_id) if ref_id else None
    knob_ref: dict[str, dict] = {}
    for r in case["runs"]:
        if r.get("knob_reference") and _ok(r):
            knob_ref[r["knob"]] = r
    for r in case["runs"]:
        r["features"] = curve_features(r["curve"]) if r.get("curve") else None
        r["errors"] = curve_errors(ref["curve"], r["curve"]) if (_ok(ref) and r.get("curve")) else None
        kr = knob_ref.get(r["knob"])
        r["knob_errors"] = curve_errors(kr["curve"], r["curve"]) if (kr and r.get("curve")) else None
    ref_hash = ref.get("scene_hash") if ref else None  # the reference may also be a sweep's member
    front_pool = [
        r
        for r in case["runs"]
        if _ok(r)
        and r["id"] != ref_id
        and r["errors"] is not None
        and r.get("scene_hash") != ref_hash
        and not r.get("same_as")
    ]
    case["pareto"] = {}
    for c in COSTS:
        idx = pareto_front([float(r["cost"][c]) for r in front_pool], [float(r["errors"][PRIMARY]) for r in front_pool])
        case["pareto"][c] = [front_pool[i]["id"] for i in idx]
    case["scatter"] = _scatter(case)
    return case


def _scatter(case: dict[str, Any]) -> dict[str, Any]:
    """Scatter between statistically equal RVEs (same size, other seed): per size, the mean L2
    distance of the other seeds' curves from seed 1's and the coefficient of variation of peak q."""
    by_size: dict[Any, dict[int, dict]] = {}
    for r in case["runs"]:
        if not _ok(r):
            continue
        seed, size = r.get("seed"), r.get("n_grains")
        if seed is None or size is None:
            continue
        if r["knob"] in ("RVE size", "seed (scatter)", "base"):
            by_size.setdefault(size, {})[seed] = r
    out: dict[str, Any] = {}
    for size, seeds in sorted(by_size.items()):
        if len(seeds) < 2 or 1 not in seeds:
            continue
        first = seeds[1]
        l2 = [curve_errors(first["curve"], r["curve"])["l2_rel"] for s, r in seeds.items() if s != 1]
        peaks = np.array([curve_features(r["curve"])["peak_q"] for r in seeds.values()])
        out[str(size)] = {
            "seeds": sorted(seeds),
            "l2_rel_mean": float(np.mean(l2)),
            "peak_q_cv": float(np.std(peaks, ddof=1) / np.mean(peaks)) if len(peaks) > 1 else math.nan,
        }
    return out
