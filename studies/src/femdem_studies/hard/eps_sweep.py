"""Case 6: the ε sweep of the numerical tangent (paper eq. 6) on a dense and a loose packing.

For a base increment ``ΔF0`` (biaxial: ``diag(+0.5, -1) x 1e-4``) the forward difference
``A_f(ε) = [P(ΔF0 + ε E_kL) - P(ΔF0)] / ε`` and the central one ``A_c(ε)`` are formed for ε from
1e-9 to 1e-1, with two relaxation schedules:

* ``fixed``: loading in ``substeps`` sub-steps, then exactly ``fixed_steps`` steps (a smooth,
  deterministic map ΔF -> P while no contact opens or closes);
* ``tolerance``: relaxation until the unbalanced-force and stress-change tests hold, with the
  loading sub-steps derived from max|ΔF| (``substeps=None``, as the scenes) or fixed.

The error is ``|A_f(ε) - A_f,ref| / |A_c,ref|`` with ``A_f,ref`` (``A_c,ref``) the forward
(central) difference at ``ε_ref = 3e-7`` of the same schedule with the sub-steps fixed: the
one-sided (two-sided) small-ε limit; they differ where contacts slide (incremental nonlinearity,
reported as ``forward_vs_central_at_eps_ref``).  The left branch
(∝ 1/ε) is the noise floor of P, the right branch the truncation (∝ ε: contacts opening and
closing, sliding).  Measured: with a fixed sub-step count the map ΔF -> P of a dense packing is
smooth down to ε = 1e-9 for both schedules (the stopping step of the tolerance test does not move
for a tiny ε), so the noise floor is round-off; a loose frictional packing is only piecewise
smooth (contacts at the Coulomb limit or just touching switch at ε ~ 1e-7), a floor of ~0.5 %;
with ``substeps=None`` the ε on F_xx adds a loading sub-step (known weak spot (a), now avoided by
the job field ``Job.substeps_like``) and the forward difference carries a jump / ε.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from femdem_rve.job import run_increment

from .common import base_params, result, tiny_packing

__all__ = ["tangent_fd", "sweep", "case_eps_sweep"]

DF0 = np.diag([1e-4, -0.5e-4])  # max|ΔF0| = 5 strain_per_step exactly: + ε on F_xx adds a sub-step
EPS_DEFAULT = 2e-5
EPS_REF = 3e-7  # not on the sampled grid


def _directions():
    D = np.zeros((4, 2, 2))
    for m, (k, L) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        D[m, k, L] = 1.0
    return D


def tangent_fd(state, params, eps: float, scheme: str, mode: str, P0=None) -> np.ndarray:
    """(2, 2, 2, 2) finite-difference tangent of ``run_increment`` at ``ΔF0`` (A[i, J, k, L])."""

    def P(dF):
        return run_increment(state, dF, params, mode=mode)[1].P

    D = _directions()
    A = np.zeros((2, 2, 2, 2))
    base = P(DF0) if (scheme == "forward" and P0 is None) else P0
    for m in range(4):
        k, L = divmod(m, 2)
        if scheme == "forward":
            A[:, :, k, L] = (P(DF0 + eps * D[m]) - base) / eps
        else:
            A[:, :, k, L] = (P(DF0 + eps * D[m]) - P(DF0 - eps * D[m])) / (2 * eps)
    return A


def sweep(state, params, mode: str, eps_values, ref_params=None) -> dict:
    """Forward and central errors for every ε against their own small-ε limits (forward and central
    differences at ``EPS_REF`` with ``ref_params``, default ``params``).  A frictional packing is
    incrementally nonlinear (sliding contacts answer +ε and -ε differently), so the forward limit
    is one-sided and differs from the central one; that gap is returned as ``one_sided_gap``."""

    P0 = run_increment(state, DF0, params, mode=mode)[1].P
    pref = ref_params or params
    P0_ref = run_increment(state, DF0, pref, mode=mode)[1].P
    A_f_ref = tangent_fd(state, pref, EPS_REF, "forward", mode, P0=P0_ref)
    A_c_ref = tangent_fd(state, pref, EPS_REF, "central", mode)
    nref = np.linalg.norm(A_c_ref)
    fwd, cen = [], []
    for e in eps_values:
        fwd.append(np.linalg.norm(tangent_fd(state, params, e, "forward", mode, P0=P0) - A_f_ref) / nref)
        cen.append(np.linalg.norm(tangent_fd(state, params, e, "central", mode) - A_c_ref) / nref)
    return {
        "forward": np.array(fwd),
        "central": np.array(cen),
        "A_ref_norm_Pa": float(nref),
        "one_sided_gap": float(np.linalg.norm(A_f_ref - A_c_ref) / nref),
    }


def _at(eps_values, err, e):
    return float(np.exp(np.interp(np.log(e), np.log(eps_values), np.log(np.maximum(err, 1e-300)))))


def case_eps_sweep(quick: bool = True, figure: str | None = None) -> dict:
    """Case 6 on a dense (compaction friction 0) and a loose (compaction friction 30°) packing."""
    n = 40 if quick else 200
    eps_values = np.array([1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-2, 1e-1]) if quick else np.logspace(-9, -1, 25)
    eps_values = np.unique(np.r_[eps_values, EPS_DEFAULT])  # the default itself is sampled
    t0 = time.perf_counter()
    p = base_params(tol_unbalanced=1e-4, tol_stress=1e-6)
    fixed = dataclasses.replace(p, substeps=5, fixed_steps=1000)
    tol_fixed = dataclasses.replace(p, substeps=5)
    schedules = {  # name: (params, mode, reference params)
        "fixed": (fixed, "fixed", fixed),
        "tolerance, substeps from |ΔF|": (p, "relax", tol_fixed),
        "tolerance, substeps fixed": (tol_fixed, "relax", tol_fixed),
    }
    curves, margins = {}, {}
    for pack, fric in (("dense", 0.0), ("loose", 30.0)):
        st = tiny_packing(n, p, friction_deg=fric)
        phi = float(np.sum(np.pi * st.radius**2) / abs(np.linalg.det(st.h)))
        for name, (pp, mode, pref) in schedules.items():
            c = sweep(st, pp, mode, eps_values, ref_params=pref)
            key = f"{pack} / {name}"
            curves[key] = c
            k = int(np.argmin(c["forward"]))
            margins[key] = {
                "solid_fraction": phi,
                "best_eps": float(eps_values[k]),
                "best_forward_err": float(c["forward"][k]),
                "forward_err_at_default": _at(eps_values, c["forward"], EPS_DEFAULT),
                "central_err_at_default": _at(eps_values, c["central"], EPS_DEFAULT),
                "central_err_at_best": float(c["central"][k]),
                "noise_floor_forward_err_at_1e-9": float(c["forward"][0]),
                "truncation_forward_err_at_1e-1": float(c["forward"][-1]),
                "forward_vs_central_at_eps_ref": c["one_sided_gap"],
                "A_ref_norm_Pa": c["A_ref_norm_Pa"],
            }
    if figure:
        _plot(eps_values, curves, figure, n)
    observed = {
        "all errors finite": all(
            np.all(np.isfinite(c["forward"])) and np.all(np.isfinite(c["central"])) for c in curves.values()
        )
    }
    known = {
        pack: margins[f"{pack} / tolerance, substeps from |ΔF|"]["forward_err_at_default"]
        for pack in ("dense", "loose")
    }
    margins["eps"] = eps_values
    margins["curves"] = {k: {"forward": v["forward"], "central": v["central"]} for k, v in curves.items()}
    margins["wall_s"] = time.perf_counter() - t0
    return result("eps-sweep", observed, margins, substep_jump_forward_err_at_default=known)


def _plot(eps_values, curves, path, n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, pack in zip(axes, ("dense", "loose")):
        for key, c in curves.items():
            if not key.startswith(pack):
                continue
            name = key.split(" / ", 1)[1]
            ax.loglog(eps_values, np.maximum(c["forward"], 1e-16), "o-", label=f"forward, {name}")
            ax.loglog(eps_values, np.maximum(c["central"], 1e-16), "s:", label=f"central, {name}", alpha=0.6)
        ax.axvline(EPS_DEFAULT, color="0.5", ls="--", label="ε = 2e-5 (default)")
        ax.set_title(f"{pack} packing")
        ax.set_xlabel("perturbation ε")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("|A_FD(ε) − A_FD,ref| / |A_ref|")
    axes[1].legend(fontsize=7)
    fig.suptitle(
        f"RVE numerical tangent, {n} grains: ε sweep (reference: forward / central difference "
        "at ε = 3e-7, sub-steps fixed)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
