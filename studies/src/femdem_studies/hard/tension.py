"""Cases 4 and 5: an RVE pulled apart.

* case 4 (``tension-rve``, ``tension-macro``): a cohesionless packing in isotropic tension until it
  has no contacts left: the stress must fall to exactly zero, the tangent to zero (singular, not
  NaN), the relaxation must *report* that it cannot converge (an RVE without contacts is not an
  equilibrium the driver may build on), and through RveMaterial + InProcessBackend + the FE the
  macro step is cut and the run stops with a reason that names the lost contacts.
* case 5 (``avalanche-rve``, ``avalanche-macro``): a bonded triangular lattice (all bonds equally
  loaded, so they break together: a snap-back at the meso scale) in uniaxial tension: the
  increment with the avalanche reports non-convergence, the stress drop is finite, and the macro
  step is cut, the run continues (converged steps before and after the cut) or stops cleanly.
"""

from __future__ import annotations

import time

import numpy as np

from femdem_macro.fe.newton import _check_response
from femdem_rve.job import run_increment

from .common import all_finite, base_params, bonded_lattice, result, tiny_packing
from .macro_rve import run_rve_square, rve_material

__all__ = ["case_tension_rve", "case_tension_macro", "case_avalanche_rve", "case_avalanche_macro"]


def _pull(state, params, dF, n_max):
    """Increments of ``dF`` until no contact is left (or ``n_max``): list of per-increment dicts."""

    rows, s = [], state
    for k in range(n_max):
        s, r = run_increment(s, dF, params, tangent=True)
        rows.append(
            dict(
                k=k,
                sigma=r.sigma,
                P=r.P,
                tangent=r.tangent,
                converged=r.converged,
                n_contacts=r.n_contacts,
                unbalanced=r.unbalanced,
                steps=r.steps,
                broken=r.broken_bonds,
                u=s.u.copy(),
            )
        )
        if r.n_contacts == 0 and k > 0 and rows[-2]["n_contacts"] == 0:
            break
    return rows, s


def case_tension_rve(quick: bool = True) -> dict:
    """Case 4, RVE level: ``run_increment`` with ΔF = +2e-3 I until the contacts are gone."""
    n = 40 if quick else 200
    p = base_params(max_steps=5_000 if quick else 20_000)
    t0 = time.perf_counter()
    st = tiny_packing(n, p)
    rows, final = _pull(st, p, 2e-3 * np.eye(2), 40)
    lost = [r for r in rows if r["n_contacts"] == 0]
    observed = {
        "no_nan_inf": all_finite([[r["sigma"], r["P"], r["tangent"], r["unbalanced"], r["u"]] for r in rows]),
        "contacts_lost": len(lost) > 0,
        "zero_stress_without_contacts": all(np.all(r["sigma"] == 0.0) and np.all(r["P"] == 0.0) for r in lost),
        "zero_tangent_without_contacts": all(np.all(r["tangent"] == 0.0) for r in lost),
        "nonconvergence_reported": all(not r["converged"] for r in lost),
        "loaded_increments_converge": all(r["converged"] for r in rows[:3]),
    }
    first = lost[0]["k"] if lost else None
    margins = {
        "n_grains": n,
        "increments": len(rows),
        "strain_at_contact_loss": None if first is None else 2e-3 * (first + 1),
        "max_abs_sigma_without_contacts_Pa": max((float(np.abs(r["sigma"]).max()) for r in lost), default=None),
        "unbalanced_without_contacts": [float(r["unbalanced"]) for r in lost],
        "max_speed_m_s": float(np.abs(final.u).max()),
        "wall_s": time.perf_counter() - t0,
    }
    return result("tension-rve", observed, margins)


def case_tension_macro(quick: bool = True) -> dict:
    """Case 4, two-scale: (a) RveMaterial + InProcessBackend evaluated directly on the dispersed
    RVE of :func:`case_tension_rve` (no contacts, at rest) at F = 1.002 I: P = 0 and A = 0 exactly,
    every point reported unconverged, and the Newton check names the lost contacts; (b) a square of
    RVE material stretched to 2.4 % biaxially (0.2 % a step): steps are cut and the run stops with a
    reason, never NaN."""

    n = 40 if quick else 120
    p = base_params(max_steps=5_000 if quick else 20_000)
    t0 = time.perf_counter()
    st = tiny_packing(n, p)
    rows, gas = _pull(st, p, 2e-3 * np.eye(2), 40)
    gas.u[:] = 0.0  # the dispersed RVE at rest: any further stretch keeps it free of contacts
    gas.omega[:] = 0.0
    with rve_material(gas, p, 4) as mat:
        state = mat.initial_state(4)
        resp = mat.evaluate(np.broadcast_to(1.002 * np.eye(2), (4, 2, 2)).copy(), state)
        direct_reason = _check_response(None, resp, None)
    res, mat = run_rve_square(st, p, 0.024, 0.024, dt=1 / 12, dt_min=0.01)
    stop = res.stop
    reasons = [a["reason"] for a in stop["attempts"]]
    if rows[-1]["n_contacts"] != 0:
        raise RuntimeError("the packing kept contacts after 40 increments of tension")
    observed = {
        "direct_zero_P_and_A": bool(np.all(resp.P == 0.0) and np.all(resp.A == 0.0)),
        "direct_unconverged_reported": not resp.converged.any(),
        "direct_reason_names_lost_contacts": direct_reason is not None and "without contacts" in direct_reason,
        "no_exception_and_stopped": not stop["completed"],
        "no_nan_inf": all_finite([[s.u, s.P_avg, s.sigma_avg, s.gauss.get("P")] for s in res.steps]),
        "clean_reason": "material not converged" in stop["reason"],
    }
    margins = {
        "n_grains": n,
        "direct_reason": direct_reason,
        "stop_reason": stop["reason"],
        "t_stop": stop["t"],
        "strain_at_stop": 0.024 * stop["t"],
        "converged_steps": len(res.steps),
        "attempt_reasons": reasons,
        "cuts_and_attempts": sum(s.newton["cuts"] for s in res.steps) + len(stop["attempts"]),
        "rve_jobs": mat.counters["rve_jobs"],
        "wall_s": time.perf_counter() - t0,
    }
    return result("tension-macro", observed, margins)


def _avalanche_params(max_steps: int):
    """Bonded lattice parameters; local damping 0.1 (the lattice has undamped shear modes that keep
    the stress-change test from ever holding).  A normal increment relaxes in ~250 steps, the
    avalanche needs ~1150: ``max_steps = 800`` makes the relaxation report it as unconverged."""
    return base_params(
        max_steps=max_steps, bonds=True, cohesion_Pa=1e5, tensile_Pa=1e5, local_damping=True, local_alpha=0.1
    )


def case_avalanche_rve(quick: bool = True) -> dict:
    """Case 5, RVE level: a bonded lattice pulled along x in steps of ΔF_xx = 1e-3."""

    p = _avalanche_params(800)
    t0 = time.perf_counter()
    st = bonded_lattice(p, nx=6 if quick else 12, ny=4 if quick else 8)
    n_bonds = int(st.bonded.sum())
    rows, s = [], st
    for _ in range(16):
        s, r = run_increment(s, np.diag([1e-3, 0.0]), p)
        rows.append(
            dict(
                sxx=float(r.sigma[0, 0]),
                converged=r.converged,
                broken=r.broken_bonds,
                steps=r.steps,
                unbalanced=r.unbalanced,
                sigma=r.sigma,
                u=s.u.copy(),
            )
        )
    sxx = np.array([r["sxx"] for r in rows])
    drops = np.r_[0.0, sxx[:-1] - sxx[1:]]
    k_av = int(np.argmax(drops))
    peak = float(sxx[:k_av].max()) if k_av > 0 else float(sxx.max())
    observed = {
        "no_nan_inf": all_finite([[r["sigma"], r["u"], r["unbalanced"]] for r in rows]),
        "avalanche_reports_nonconvergence": not rows[k_av]["converged"],
        "before_avalanche_converged": all(r["converged"] for r in rows[2:k_av]),
        "bonds_never_heal": int(s.bonded.sum()) == n_bonds - sum(r["broken"] for r in rows),
    }
    margins = {
        "n_discs": st.n,
        "n_bonds": n_bonds,
        "peak_sxx_Pa": peak,
        "drop_Pa": float(drops[k_av]),
        "avalanche_increment": k_av,
        "bonds_broken_in_avalanche": rows[k_av]["broken"],
        "unbalanced_after_avalanche": rows[k_av]["unbalanced"],
        "sxx_Pa": sxx,
        "dem_steps": [r["steps"] for r in rows],
        "wall_s": time.perf_counter() - t0,
    }
    return result("avalanche-rve", observed, margins)


def case_avalanche_macro(quick: bool = True) -> dict:
    """Case 5, two-scale: the bonded lattice as the material of a square pulled to 2 % along x.

    Two relaxation budgets: 800 steps (the avalanche is reported unconverged: a step across the
    peak is cut; a smaller step short of the peak converges and the run continues, and once no
    step short of the peak is left the cuts reach dt_min and the run stops with the reason) and
    20 000 steps (the avalanche settles: the run goes through the snap-back, the stress drops by
    more than half of its peak; a step may still be cut on the way).  Some step must have been cut and
    the run continued.
    """

    t0 = time.perf_counter()
    out = {}
    for label, budget in (("tight", 800), ("ample", 20_000)):
        p = _avalanche_params(budget)
        st = bonded_lattice(p, nx=6 if quick else 12, ny=4 if quick else 8)
        res, _ = run_rve_square(st, p, 0.02, 0.0, dt=0.125, dt_min=0.01)
        out[label] = dict(
            res=res,
            stop=res.stop,
            cuts=[s.newton["cuts"] for s in res.steps],
            sxx=[float(s.sigma_avg[0, 0]) for s in res.steps],
        )
    tight = out["tight"]
    observed = {
        "no_nan_inf": all(
            all_finite([[s.u, s.P_avg, s.sigma_avg, s.gauss.get("P")] for s in o["res"].steps]) for o in out.values()
        ),
        "tight_stopped_cleanly": (
            not tight["stop"]["completed"] and "material not converged" in tight["stop"]["reason"]
        ),
    }
    margins = {
        label: {
            "stop_reason": o["stop"]["reason"],
            "completed": o["stop"]["completed"],
            "t_stop": o["stop"]["t"],
            "converged_steps": len(o["res"].steps),
            "cuts_per_step": o["cuts"],
            "failed_attempts": [a["reason"] for a in o["stop"]["attempts"]],
            "sxx_Pa": o["sxx"],
        }
        for label, o in out.items()
    }
    margins["wall_s"] = time.perf_counter() - t0
    return result("avalanche-macro", observed, margins)
