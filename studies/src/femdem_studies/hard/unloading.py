"""Case 3: unloading and reloading mid-test, DEM element level (``run_increment`` on a strain path).

A dense packing (compacted frictionless to p0, then friction 30°) is sheared isochorically,
ΔF = diag(+1, -1) x 5e-4 per increment (tolerance relaxation), for 24 increments (the secant
modulus of q = σ_xx - σ_yy has dropped to about a third: contacts slide), then cycled three times
(unload 4, reload 4 increments), then loaded on for 4 increments.  Must hold (criteria in
tests/hard/criteria.py; the case only measures):

* unloading is stiffer than loading: the first unloading increment's modulus dq/dγ exceeds the
  last loading increment's by a factor > 1.5 (sliding contacts stick on reversal).  The
  contact-network tangent's shear part is reported (it barely changes: few contacts sit exactly
  at the Coulomb limit after relaxation, and the affine estimate is ~3x the loading modulus);
* no ratcheting beyond the physical one: the stress at the top of successive cycles changes by
  less each cycle (shakedown, |Δ_k+1| <= |Δ_k| + 2 % of the cycle's stress range), and after the
  cycles loading resumes past the cycle top with a modulus below the unloading one;
* everything finite, every relaxation converged.
"""

from __future__ import annotations

import time

import numpy as np

from femdem_rve.job import run_increment

from .common import all_finite, base_params, result, tiny_packing

__all__ = ["case_unloading"]


def case_unloading(quick: bool = True) -> dict:
    n = 60 if quick else 200
    p = base_params(friction_deg=30.0, tol_unbalanced=1e-4, tol_stress=1e-6, max_steps=50_000)
    t0 = time.perf_counter()
    st = tiny_packing(n, p, friction_deg=0.0)
    de = 5e-4
    n_load = 24
    path = [1] * n_load + ([-1] * 4 + [1] * 4) * 3 + [1] * 4
    s, rows = st, []
    q_prev = float(st.sigma[0, 0] - st.sigma[1, 1])
    for k, sgn in enumerate(path):
        s, r = run_increment(s, sgn * de * np.diag([1.0, -1.0]), p, tangent=True)
        q = float(r.sigma[0, 0] - r.sigma[1, 1])
        A = r.tangent  # shear modulus of the direction diag(1, -1): d(P_xx - P_yy)/d(gamma)
        a_shear = float(A[0, 0, 0, 0] - A[0, 0, 1, 1] - A[1, 1, 0, 0] + A[1, 1, 1, 1])
        rows.append(
            dict(k=k, q=q, sigma=r.sigma, converged=r.converged, modulus=(q - q_prev) / (sgn * de), A_shear=a_shear)
        )
        q_prev = q
    load_last, unload_first = rows[n_load - 1], rows[n_load]
    tops = [rows[n_load - 1 + 8 * c]["q"] for c in range(4)]  # q at the top of each cycle
    rng = abs(rows[n_load + 3]["q"] - rows[n_load - 1]["q"])  # stress range of the first unloading
    d_tops = np.abs(np.diff(tops))
    resume = rows[-4:]
    observed = {
        "no_nan_inf": all_finite([[x["sigma"], x["A_shear"]] for x in rows]),
        "all_relaxations_converged": all(x["converged"] for x in rows),
        "loading resumes above the cycle top, softer than unloading": (
            resume[-1]["q"] > tops[-1] and resume[0]["modulus"] < unload_first["modulus"]
        ),
    }
    margins = {
        "n_grains": n,
        "loading_modulus_Pa": load_last["modulus"],
        "unloading_modulus_Pa": unload_first["modulus"],
        "ratio": unload_first["modulus"] / load_last["modulus"],
        "A_shear_loading_Pa": load_last["A_shear"],
        "A_shear_unloading_Pa": unload_first["A_shear"],
        "resume_modulus_Pa": resume[0]["modulus"],
        "top_stresses_Pa": tops,
        "top_drifts_Pa": d_tops,
        "cycle_range_Pa": rng,
        "q_Pa": [x["q"] for x in rows],
        "wall_s": time.perf_counter() - t0,
    }
    return result("unloading", observed, margins)
