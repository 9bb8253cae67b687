"""Micro descriptors of one RVE: their names, definitions and the check they pass at the edge.

The DEM worker computes them at the end of a job's base run (:func:`femdem_rve.micro.micro_descriptors`)
and sends them in ``Result.info["micro"]``, a map of plain values (msgpack, no new message field,
so no protocol version change: an older driver ignores the entry). The macro side reads them with
:func:`micro_from_info`, which refuses a malformed entry with a ``ValueError`` naming the key, and
writes them per Gauss point under the names ``micro_<name>`` (step records of ``results.json``,
the Gauss-point VTU, the REST fields). Definitions, per RVE (2D discs, per metre thickness):

``coordination`` [-]
    Mechanical coordination number with the rattlers removed (Thornton 2000):
    ``Z_m = (2 N_c - N_1) / (N_p - N_0 - N_1)``, N_c the active contacts, N_p the discs, N_0 and
    N_1 the discs with no and with one contact (0 when every disc is a rattler).
``coordination_all`` [-]
    ``Z = 2 N_c / N_p`` over all discs.
``solid_fraction`` [-]
    ``sum(pi r^2) / |det h|`` (overlaps counted twice; contraction raises it).
``fabric`` (2, 2) [-]
    ``Phi = (1 / N_c) sum_c n_c (x) n_c``, n_c the unit branch vector of contact c (trace 1;
    zeros without contacts).
``fabric_anisotropy`` [-]
    ``a = 2 (Phi_1 - Phi_2)`` from the principal values of Phi (Rothenburg & Bathurst 1989: the
    ``a`` of ``E(theta) = (1 + a cos 2(theta - theta_a)) / (2 pi)``); 0 isotropic, 2 all contacts
    along one direction.
``sliding_fraction`` [-]
    ``N_s / N_c``: unbonded active contacts at the Coulomb limit, ``|F_s| >= (1 - SLIDING_TOL) F_n tan mu``
    with ``F_n = k_n delta`` the elastic normal force (an intact bond never slides; with ``mu = 0``
    every unbonded contact is at its limit); 0 without contacts.
``broken_bonds`` [-]
    Bonds broken since the RVE was prepared (cumulative; 0 for a cohesionless material).
``n_contacts``, ``n_rattlers`` [-]
    N_c and N_0 + N_1.

An active contact is an overlapping pair (``|l| < r_i + r_j``) or an intact bond, the pairs the
DEM's contact law gives a force.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["MICRO_FIELDS", "MICRO_PREFIX", "SLIDING_TOL", "fabric_anisotropy", "micro_from_info", "gauss_micro_fields"]

#: relative tolerance of the Coulomb limit in ``sliding_fraction``
SLIDING_TOL = 1e-6

#: prefix of the per-Gauss-point names (``micro_coordination``, ...)
MICRO_PREFIX = "micro_"

#: name -> (shape of one RVE's value, unit, short definition)
MICRO_FIELDS: dict[str, tuple[tuple[int, ...], str, str]] = {
    "coordination": ((), "-", "mechanical coordination number (2 N_c - N_1) / (N_p - N_0 - N_1), rattlers removed"),
    "coordination_all": ((), "-", "2 N_c / N_p over all discs"),
    "solid_fraction": ((), "-", "disc area / cell area"),
    "fabric": ((2, 2), "-", "(1 / N_c) sum n (x) n over active contacts"),
    "fabric_anisotropy": ((), "-", "2 (Phi_1 - Phi_2), Rothenburg & Bathurst"),
    "sliding_fraction": ((), "-", "contacts at the Coulomb limit / active contacts"),
    "broken_bonds": ((), "-", "bonds broken since preparation (cumulative)"),
    "n_contacts": ((), "-", "active contacts N_c"),
    "n_rattlers": ((), "-", "discs with fewer than 2 contacts, N_0 + N_1"),
}


def fabric_anisotropy(fabric: np.ndarray) -> np.ndarray:
    """``a = 2 (Phi_1 - Phi_2) = 2 sqrt((Phi_xx - Phi_yy)^2 + 4 Phi_xy^2)`` of a batch of fabric
    tensors (..., 2, 2) (symmetrized first); shape (...)."""
    f = np.asarray(fabric, dtype=np.float64)
    dxy = 0.5 * (f[..., 0, 1] + f[..., 1, 0])
    return 2.0 * np.sqrt((f[..., 0, 0] - f[..., 1, 1]) ** 2 + 4.0 * dxy**2)


def micro_from_info(info: dict[str, Any]) -> dict[str, Any] | None:
    """The ``micro`` entry of a result's ``info``, checked: None when absent (an older worker, a
    job kind without a DEM run); else ``{name: float | (2, 2) ndarray}`` for every name of
    :data:`MICRO_FIELDS`, finite, with its shape. Raises ValueError naming the bad key."""
    raw = info.get("micro")
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ValueError(f"info['micro']: expected a map, got {type(raw).__name__}")
    out: dict[str, Any] = {}
    for name, (shape, _, _) in MICRO_FIELDS.items():
        if name not in raw:
            raise ValueError(f"info['micro'][{name!r}]: missing")
        try:
            a = np.asarray(raw[name], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"info['micro'][{name!r}]: not a number or array of numbers") from None
        if a.shape != shape:
            raise ValueError(f"info['micro'][{name!r}]: shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"info['micro'][{name!r}]: not finite")
        out[name] = a.copy() if shape else float(a)
    return out


def gauss_micro_fields(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per Gauss point ``micro_<name>`` arrays ((n,) or (n, 2, 2)) from the base runs' ``info`` of n
    points, checked with :func:`micro_from_info`; empty when any point has no ``micro`` entry."""
    micro = [micro_from_info(d) for d in infos]
    if not micro or any(m is None for m in micro):
        return {}
    out = {}
    for name in MICRO_FIELDS:
        vals = [m[name] for m in micro if m is not None]
        a = np.array(vals, dtype=np.float64)
        if name in ("broken_bonds", "n_contacts", "n_rattlers"):
            a = a.astype(np.int64)
        out[MICRO_PREFIX + name] = a
    return out
