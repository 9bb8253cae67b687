"""Micro descriptors of a periodic RVE state: coordination, solid fraction, fabric, sliding, bonds.

One pass over the contact arrays of an :class:`~femdem_rve.state.RveState` (:func:`contact_sums`,
a numba loop), computed once at the end of a job's base run (:func:`femdem_rve.job.run_stack`),
after the DEM: nothing here feeds back into the run. The definitions (and the names the macro side writes) are those of
:mod:`femdem_protocol.micro`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from femdem_protocol import detmath
from femdem_protocol.micro import SLIDING_TOL, fabric_anisotropy

from .state import RveState

__all__ = ["contact_sums", "micro_descriptors"]


@njit(cache=True, nogil=True)
def contact_sums(s, h, pi, pj, img, radius, fs, bonded, kn_const, e_mod, tan_mu, tol):
    """One pass over the stored contacts (m,): ``(n_c, per_disc (n,), phi (2, 2), n_sliding)``.

    A contact is active when ``|l| < r_i + r_j`` (``l = h (s_j - s_i + img)``) or its bond is intact
    (``bonded`` (m,) uint8, or empty without bonds); ``phi`` the sum of ``n (x) n`` over the active
    ones; sliding: unbonded, ``F_n = k_n (r_i + r_j - |l|) > 0`` and ``|F_s| >= (1 - tol) F_n tan_mu``,
    ``k_n = kn_const`` when > 0 else ``2 E r_i r_j / (r_i + r_j)`` [N/m/m].
    """
    n_c = 0
    n_slide = 0
    per_disc = np.zeros(radius.shape[0], np.int64)
    phi = np.zeros((2, 2))
    has_bonds = bonded.shape[0] > 0
    for c in range(pi.shape[0]):
        i = pi[c]
        j = pj[c]
        dx = s[j, 0] - s[i, 0] + img[c, 0]
        dy = s[j, 1] - s[i, 1] + img[c, 1]
        lx = h[0, 0] * dx + h[0, 1] * dy
        ly = h[1, 0] * dx + h[1, 1] * dy
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = lx * lx + ly * ly
        is_bonded = has_bonds and bonded[c] != 0
        if d2 >= rsum * rsum and not is_bonded:
            continue
        n_c += 1
        per_disc[i] += 1
        per_disc[j] += 1
        d = np.sqrt(d2)
        nx = lx / d
        ny = ly / d
        phi[0, 0] += nx * nx
        phi[0, 1] += nx * ny
        phi[1, 1] += ny * ny
        if not is_bonded:
            kn = kn_const if kn_const > 0.0 else e_mod * 2.0 * ri * rj * (1.0 / rsum)
            fn_el = kn * (rsum - d)
            if fn_el > 0.0 and abs(fs[c]) >= (1.0 - tol) * max(fn_el * tan_mu, 0.0):
                n_slide += 1
    phi[1, 0] = phi[0, 1]
    return n_c, per_disc, phi, n_slide


def micro_descriptors(state: RveState, params) -> dict:
    """The micro descriptors of ``state`` (:mod:`femdem_protocol.micro`) as plain Python values:
    floats, ints and ``fabric`` as a nested (2, 2) list (one pass of :func:`contact_sums`).

    Parameters
    ----------
    state : the RVE after a run (forces ``fn, fs`` [N/m] of its current configuration).
    params : its :class:`~femdem_rve.params.DemParams` (``kn`` or ``E`` [Pa], ``friction_deg``) for
        the Coulomb limit ``F_n tan mu``, ``F_n = k_n (r_i + r_j - |l|)``.
    """
    n = state.n
    bonded = np.zeros(0, np.uint8) if state.bonded is None else np.ascontiguousarray(state.bonded, np.uint8)
    n_c, per_disc, phi, n_slide = contact_sums(
        state.s,
        np.ascontiguousarray(state.h, np.float64),
        state.pi,
        state.pj,
        state.img,
        state.radius,
        state.fs,
        bonded,
        float(params.kn) if params.kn is not None else 0.0,
        float(params.E),
        float(detmath.tan(detmath.radians(params.friction_deg))),
        SLIDING_TOL,
    )
    n0 = int(np.count_nonzero(per_disc == 0))
    n1 = int(np.count_nonzero(per_disc == 1))
    denom = n - n0 - n1
    z_m = (2.0 * n_c - n1) / denom if denom > 0 else 0.0
    area = float(abs(state.h[0, 0] * state.h[1, 1] - state.h[0, 1] * state.h[1, 0]))
    solid = float(np.pi * np.sum(state.radius**2) / area)
    fabric = phi / n_c if n_c else np.zeros((2, 2))
    sliding = n_slide / n_c if n_c else 0.0
    return {
        "coordination": float(z_m),
        "coordination_all": float(2.0 * n_c / n) if n else 0.0,
        "solid_fraction": solid,
        "fabric": fabric.tolist(),
        "fabric_anisotropy": float(fabric_anisotropy(fabric)),
        "sliding_fraction": float(sliding),
        "broken_bonds": int(state.broken_bonds),
        "n_contacts": int(n_c),
        "n_rattlers": n0 + n1,
    }
