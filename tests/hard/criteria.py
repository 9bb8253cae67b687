"""The pass/fail criteria of the hard cases (issue 9), on the records of ``femdem_studies.hard``.

A case (``case_<name>(quick)``) measures and records: ``observed`` (threshold-free facts of the run:
it completed, everything is finite, a refusal named its field, two runs are bit-identical) and
``margins`` (the measured figures).  What must hold, with its thresholds, is here: :func:`checks` maps
every criterion of a record's case to a bool, named as the check it replaces in ``docs/stability.md``.
``femdem bench hard`` writes the records without judging them.
"""
import numpy as np

__all__ = ["CRITERIA", "checks", "ENERGY_BOUND", "MAX_DROP", "STIFFER", "DRIFT"]

# case 8: largest total energy over its start, per variant of femdem_studies.hard.timestep.VARIANTS
ENERGY_BOUND = {"viscous-0.5 (scene default)": 1.02, "viscous-0.9": 1.02, "undamped-ks0.5-0.9": 1.10,
                "undamped-ks0-0.3": 1.25, "undamped-ks0-0.9": 1.10}
# case 8: variants allowed to exceed their bound (reported, not judged); none since the network bound
KNOWN_UNSTABLE: tuple = ()
MAX_DROP = 0.25   # case 1: the largest drop of q in one step after the peak, as a fraction of the peak
STIFFER = 1.5     # case 3 two-scale: unloading modulus / loading modulus before the reversal must exceed this
DRIFT = 0.05      # case 3 two-scale: |q_reload(eps_rev) - q_rev| / q_rev must stay below this


def _tension_rve(r):
    return {}


def _tension_macro(r):
    m = r["margins"]
    return {"steps_before_loss_converged": m["converged_steps"] >= 1,
            "step_cut_before_stop": m["cuts_and_attempts"] >= 2}


def _avalanche_rve(r):
    m = r["margins"]
    return {"avalanche_happens": m["drop_Pa"] > 0.5 * m["peak_sxx_Pa"] and m["bonds_broken_in_avalanche"] >= 2}


def _avalanche_macro(r):
    tight, ample = r["margins"]["tight"], r["margins"]["ample"]
    sxx = np.asarray(ample["sxx_Pa"], float)
    return {
        "tight_steps_before_peak_converge": tight["converged_steps"] >= 2,
        "tight_failed_step_cut_then_clean_stop": ((len(tight["failed_attempts"]) >= 2 or sum(tight["cuts_per_step"]) > 0)
                                                  and r["observed"]["tight_stopped_cleanly"]),
        "a_step_was_cut_and_the_run_continued": sum(tight["cuts_per_step"]) + sum(ample["cuts_per_step"]) > 0,
        "ample_runs_through_snap_back": bool(ample["completed"]) and sxx.size > 0
        and float(sxx[int(np.argmax(sxx)):].min()) < 0.5 * float(sxx.max()),
    }


def _timestep(r):
    v = r["margins"]["variants"]
    return {f"stable: {k}": bool(q["finite"] and q["E_max_over_E0"] <= ENERGY_BOUND[k])
            for k, q in v.items() if k not in KNOWN_UNSTABLE}


def _extremes(r):
    m = r["margins"]
    return {f"{name}: ran or refused with a reason": o["status"] == "ran"
            or (o["status"] == "refused" and len(o.get("reason", "")) > 20)
            for name, o in m.items() if isinstance(o, dict)}


def _eps_sweep(r):
    m = r["margins"]
    out = {}
    for pack in ("dense", "loose"):
        for name in ("fixed", "tolerance, substeps fixed"):
            key = f"{pack} / {name}"
            q = m[key]
            out[f"{key}: default eps error < 2 %"] = q["forward_err_at_default"] < 2e-2
            out[f"{key}: no noise blow-up down to 1e-9 (< 10 x min + 1e-4)"] = (
                q["noise_floor_forward_err_at_1e-9"] < 10 * q["best_forward_err"] + 1e-4)
            out[f"{key}: truncation branch measured (err(1e-1) > 10 err(2e-5))"] = (
                q["truncation_forward_err_at_1e-1"] > 10 * q["forward_err_at_default"])
            k = int(np.argmin(np.asarray(m["curves"][key]["forward"], float)))
            out[f"{key}: V-shaped (minimum strictly inside 1e-9 .. 1e-1)"] = 0 < k < len(m["eps"]) - 1
    return out


def _restart(r):
    return {}


def _rotation(r):
    a, v = r["margins"]["analytic"], r["margins"]["rve"]
    return {
        "analytic: P = R P(U) (1e-9)": a["P_rel_err"] < 1e-9,
        "analytic: sigma = R sigma(U) R^T (1e-9)": a["sigma_rel_err"] < 1e-9,
        "analytic: principal stresses constant (1e-9)": a["principal_spread_rel"] < 1e-9,
        "analytic: no work in the rotation (1e-9 psi A)": a["W_rotation_over_psiA"] < 1e-9,
        "analytic: stretch work = psi A (2 %)": abs(a["W_stretch_over_psiA"] - 1) < 0.02,
        "rve: sigma = R sigma0 R^T (1e-3)": v["sigma_rel_err"] < 1e-3,
        "rve: no work in the rotation (1e-4 p0 1e-3 A)": abs(v["W_rotation_J_per_m"]) < 1e-4 * v["W_scale_J_per_m"],
    }


def _unloading(r):
    m = r["margins"]
    d = np.asarray(m["top_drifts_Pa"], float)
    return {
        "unloading_stiffer_than_loading (1.5x)": m["unloading_modulus_Pa"] > 1.5 * m["loading_modulus_Pa"] > 0,
        "shakedown: top-stress drift decreases": bool(np.all(d[1:] <= d[:-1] + 0.02 * m["cycle_range_Pa"])),
    }


def _two_scale_run(m):
    """The criterion every two-scale hard case makes: every step's residual within the scene's tolerance."""
    tol = m["residual_tolerance"]
    mx = m["residual_over_scale"]["max"] if isinstance(m["residual_over_scale"], dict) else m["residual_over_scale"]
    return {f"every_step_residual_below_{tol:g}": mx is not None and mx <= tol * (1 + 1e-9)}


def _through_peak(r):
    m = r["margins"]
    return {
        **_two_scale_run(m),
        "recorded_residuals_reproduced": bool(m["recorded_residual_error"] < 1e-6),
        "peak_inside_and_softening": 0 < m["peak_index"] < m["curve_points"] - 1 and m["final_q_Pa"] < 0.95 * m["peak_q_Pa"],
        f"largest_step_drop_below_{MAX_DROP:g}_of_peak": m["curve_points"] - m["peak_index"] > 1
        and m["max_q_drop_after_peak_Pa"] <= MAX_DROP * m["peak_q_Pa"],
    }


def _unloading_macro(r):
    m = r["margins"]
    k_load, k_unload = m["loading_modulus_Pa"], m["unloading_modulus_branch_Pa"]
    return {
        **_two_scale_run({"residual_tolerance": m["residual_tolerance"],
                          "residual_over_scale": m["residual_over_scale_max"]}),
        f"unloading_stiffer_than_loading ({STIFFER:g}x)": bool(k_load > 0 and k_unload > STIFFER * k_load),
        f"reload_returns_within_{DRIFT:g}_of_reversal_q": bool(abs(m["drift"]) < DRIFT),
    }


CRITERIA = {"tension-rve": _tension_rve, "tension-macro": _tension_macro, "avalanche-rve": _avalanche_rve,
            "avalanche-macro": _avalanche_macro, "timestep": _timestep, "extremes": _extremes,
            "eps-sweep": _eps_sweep, "restart": _restart, "rotation": _rotation, "unloading": _unloading,
            "through-peak": _through_peak, "unloading-macro": _unloading_macro}


def checks(res: dict) -> dict:
    """Every check of a hard case's record ``res``: its observed facts (each must be true) and the
    criteria of its case on its margins; name -> bool."""
    return {**{k: bool(v) for k, v in res["observed"].items()},
            **{k: bool(v) for k, v in CRITERIA[res["case"]](res).items()}}
