"""Micro descriptors of a periodic RVE state: coordination, solid fraction, fabric, sliding, bonds.

Pure numpy over the contact arrays of an :class:`~femdem_rve.state.RveState`, computed once at the
end of a job's base run (:func:`femdem_rve.job.run_stack`), after the DEM: nothing here feeds back
into the run. The definitions (and the names the macro side writes) are those of
:mod:`femdem_protocol.micro`.
"""

from __future__ import annotations

import numpy as np

from femdem_protocol import contact_scales, detmath
from femdem_protocol.micro import SLIDING_TOL, fabric_anisotropy

from .state import RveState

__all__ = ["active_contacts", "micro_descriptors"]


def _branches(state: RveState) -> np.ndarray:
    """Branch vectors ``l_c = h (s_j - s_i + img_c)`` (m, 2) [m] of the stored contacts."""
    ds = state.s[state.pj] - state.s[state.pi] + state.img
    return ds @ np.asarray(state.h).T


def active_contacts(state: RveState, branches: np.ndarray | None = None) -> np.ndarray:
    """Mask (m,) of the contacts that carry a force: ``|l_c| < r_i + r_j`` or an intact bond."""
    br = _branches(state) if branches is None else branches
    rsum = state.radius[state.pi] + state.radius[state.pj]
    act = np.einsum("ci,ci->c", br, br) < rsum * rsum
    if state.bonded is not None:
        act |= np.asarray(state.bonded) != 0
    return act


def micro_descriptors(state: RveState, params) -> dict:
    """The micro descriptors of ``state`` (:mod:`femdem_protocol.micro`) as plain Python values:
    floats, ints and ``fabric`` as a nested (2, 2) list.

    Parameters
    ----------
    state : the RVE after a run (forces ``fn, fs`` [N/m] of its current configuration).
    params : its :class:`~femdem_rve.params.DemParams` (``kn`` or ``E`` [Pa], ``friction_deg``) for
        the Coulomb limit ``F_n tan mu``, ``F_n = k_n (r_i + r_j - |l|)``.
    """
    n = state.n
    br = _branches(state)
    act = active_contacts(state, br)
    pi, pj = state.pi[act], state.pj[act]
    la = br[act]
    n_c = int(act.sum())
    per_disc = np.bincount(pi, minlength=n) + np.bincount(pj, minlength=n)
    n0 = int(np.count_nonzero(per_disc == 0))
    n1 = int(np.count_nonzero(per_disc == 1))
    denom = n - n0 - n1
    z_m = (2.0 * n_c - n1) / denom if denom > 0 else 0.0
    area = float(abs(state.h[0, 0] * state.h[1, 1] - state.h[0, 1] * state.h[1, 0]))
    solid = float(np.pi * np.sum(state.radius**2) / area)
    if n_c:
        d = np.sqrt(np.einsum("ci,ci->c", la, la))
        nv = la / d[:, None]
        fabric = np.einsum("ci,cj->ij", nv, nv) / n_c
        ri, rj = state.radius[pi], state.radius[pj]
        kn = float(params.kn) if params.kn is not None else contact_scales.normal_stiffness_recip(params.E, ri, rj)
        fn_el = kn * (ri + rj - d)
        tan_mu = detmath.tan(detmath.radians(params.friction_deg))
        limit = np.maximum(fn_el * tan_mu, 0.0)
        unbonded = np.ones(n_c, bool) if state.bonded is None else np.asarray(state.bonded)[act] == 0
        at_limit = unbonded & (fn_el > 0.0) & (np.abs(state.fs[act]) >= (1.0 - SLIDING_TOL) * limit)
        sliding = float(np.count_nonzero(at_limit)) / n_c
    else:
        fabric = np.zeros((2, 2))
        sliding = 0.0
    return {
        "coordination": float(z_m),
        "coordination_all": float(2.0 * n_c / n) if n else 0.0,
        "solid_fraction": solid,
        "fabric": fabric.tolist(),
        "fabric_anisotropy": float(fabric_anisotropy(fabric)),
        "sliding_fraction": sliding,
        "broken_bonds": int(state.broken_bonds),
        "n_contacts": n_c,
        "n_rattlers": n0 + n1,
    }
