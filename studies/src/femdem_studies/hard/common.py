"""Shared pieces of the hard cases: the finiteness test, tiny packings, a bonded lattice, the record."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from femdem_protocol.plain import to_plain
from femdem_rve.job import run_increment
from femdem_rve.packing import build_contacts, make_state, prepare_rve
from femdem_rve.params import DemParams

__all__ = ["all_finite", "base_params", "tiny_packing", "bonded_lattice", "result"]


def all_finite(obj: Any) -> bool:
    """True when every number in ``obj`` (arrays, scalars, nested dicts/lists/tuples) is finite."""
    if obj is None or isinstance(obj, (str, bool)):
        return True
    if isinstance(obj, dict):
        return all(all_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(all_finite(v) for v in obj)
    a = np.asarray(obj)
    if a.dtype.kind in "fc":
        return bool(np.all(np.isfinite(a)))
    if a.dtype.kind == "O":
        return all(all_finite(v) for v in a.ravel())
    return True


def base_params(**kw):
    """Constant-stiffness, critically damped DEM parameters (kn = 1e7 N/m/m, fast to relax)."""

    # dt_safety 0.6 of the network bound ~ 0.3 sqrt(m / kn) on these dense packings
    p = DemParams(
        kn=1e7,
        ks_kn=0.5,
        friction_deg=30.0,
        dt_safety=0.6,
        tol_unbalanced=1e-3,
        tol_stress=1e-5,
        strain_per_step=2e-5,
        max_steps=20_000,
    )
    return dataclasses.replace(p, **kw)


def tiny_packing(
    n: int,
    params,
    *,
    seed: int = 3,
    d_min: float = 1e-3,
    d_max: float = 2e-3,
    p0: float = 1e5,
    friction_deg: float | None = 0.0,
):
    """A periodic packing of ``n`` discs compacted to ``p0`` [Pa] (compaction friction 0: dense)."""

    return prepare_rve(n, d_min, d_max, "uniform", 0.5, p0, seed, params, friction_deg=friction_deg)


def bonded_lattice(
    params, *, nx: int = 6, ny: int = 4, r: float = 1e-3, overlap: float = 1e-3, jitter: float = 1e-4, seed: int = 1
):
    """Triangular lattice of equal discs (radius ``r``), every contact bonded, relaxed at rest.

    Spacing ``2 r (1 - overlap)``; reduced positions are jittered by ``N(0, jitter)`` so that the
    bonds do not all break in the same sub-step.  ``ny`` must be even (periodic rows).
    """

    if ny % 2:
        raise ValueError("ny must be even for a periodic triangular lattice")
    a = 2.0 * r * (1.0 - overlap)
    pos = np.array([((i + 0.5 * (j % 2)) * a, j * a * math.sqrt(3.0) / 2.0) for j in range(ny) for i in range(nx)])
    h = np.diag([nx * a, ny * a * math.sqrt(3.0) / 2.0])
    rng = np.random.default_rng(seed)
    s = (pos / np.diag(h) + rng.normal(0.0, jitter, pos.shape)) % 1.0
    st = make_state(np.full(len(s), r), s, h, params)
    build_contacts(st)
    st.bonded = np.zeros(st.m, np.uint8)
    st, _ = run_increment(st, np.zeros((2, 2)), dataclasses.replace(params, bonds=False), mode="relax")
    st.bonded = (st.fn > 0.0).astype(np.uint8)
    for _ in range(10):  # settle with the bonds until the relaxation test holds at F = I
        st, res = run_increment(st, np.zeros((2, 2)), params, mode="relax")
        if res.converged:
            break
    else:
        raise RuntimeError("bonded lattice does not settle at rest")
    st.h0 = st.h.copy()
    st.step, st.time = 0, 0.0
    return st


def result(case: str, observed: dict[str, bool], margins: dict[str, Any], **extra) -> dict:
    """The uniform record of a case (JSON-able): ``observed`` maps threshold-free facts of the run (it
    completed, everything is finite, a refusal named its field, two runs are bit-identical) to bools,
    ``margins`` holds the measured figures, ``extra`` what else the case records.  The pass/fail
    criteria (thresholds on the margins, which facts must hold) are the tests' (tests/hard/criteria.py)."""
    return {
        "case": case,
        "observed": {k: bool(v) for k, v in observed.items()},
        "margins": to_plain(margins),
        **to_plain(extra),
    }
