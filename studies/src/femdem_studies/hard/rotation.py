"""Case 7: a prestressed specimen rotated rigidly by 90° through the macro boundary conditions.

Boundary nodes follow ``u = (R(θ) U - I) X``: first the stretch ``U`` (t in [0, 1/2], θ = 0), then
the rotation θ: 0 -> 90° at constant ``U`` (t in [1/2, 1]).  During the rotation the stress must
rotate (``P = R P(U)``, ``σ = R σ(U) R^T``, principal values constant) and the external work
``W = Σ f_reaction · Δu`` must vanish (no spurious stress or energy); the stretch work must match
the stored energy ``ψ(U) A`` (so the work measure is live).

* analytic: compressible neo-Hooke on 2 x 2 Q8 elements, tolerances 1e-9;
* RVE: RveMaterial (contact-network tangent, InProcessBackend) on 2 x 2 Q4 elements, the
  prestress being the RVE's own σ0 = -p0 I (U = I), tolerances of the DEM relaxation (1e-2).
"""

from __future__ import annotations

import time

import numpy as np

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, run
from femdem_macro.materials import NeoHookeCompressible

from .common import all_finite, base_params, result, tiny_packing
from .macro_rve import rve_material

__all__ = ["rotation", "case_rotation"]

LAMBDA, MU = 1.5e6, 1.0e6


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _program(U):
    def H(t):
        a = min(2.0 * t, 1.0)
        th = 0.5 * np.pi * max(0.0, 2.0 * t - 1.0)
        return rotation(th) @ (np.eye(2) + a * (U - np.eye(2))) - np.eye(2)

    return H


def _bcs(mesh, H):
    tol = 1e-9
    mesh.add_set("boundary", lambda X: (X[:, 0] < tol) | (X[:, 0] > 1 - tol) | (X[:, 1] < tol) | (X[:, 1] > 1 - tol))
    return [DisplacementBC("boundary", i, (lambda j: lambda t, X: X @ H(t)[j])(i)) for i in range(2)]


def _work(steps, t_from, t_to):
    """Trapezoidal ``Σ ½ (f_k + f_k+1) · (u_k+1 - u_k)`` of the boundary reactions between two times."""
    w = 0.0
    for a, b in zip(steps[:-1], steps[1:]):
        if a.t >= t_from - 1e-12 and b.t <= t_to + 1e-12:
            w += 0.5 * float(np.sum((a.f_b + b.f_b) * (b.u_b - a.u_b)))
    return w


def _run(mesh, mat, H, newton, dt):
    bcs = _bcs(mesh, H)
    nodes = mesh.node_sets["boundary"]
    prob = Problem(mesh, mat, bcs, newton=newton, stepping=SteppingSettings(dt=dt, dt_max=dt, grow=1.0))
    sys_ = prob.system()
    res = run(prob, system=sys_)
    for s in res.steps:
        s.u_b = s.u[nodes]
        s.f_b = (sys_.internal_force(s.gauss["P"]).reshape(-1, 2))[nodes]
    return res, nodes


def _analytic(quick):
    U = np.array([[1.2, 0.05], [0.05, 0.9]])
    mat = NeoHookeCompressible(LAMBDA, MU)
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    res, _ = _run(mesh, mat, _program(U), NewtonSettings(rtol=1e-12, atol=1e-6), 0.05 if quick else 0.01)
    PU = mat.stress(U[None], False)[0][0]
    sU = PU @ U.T / np.linalg.det(U)
    J = np.linalg.det(U)
    psi = 0.5 * MU * (np.trace(U.T @ U) + 1 - 3) - MU * np.log(J) + 0.5 * LAMBDA * np.log(J) ** 2
    rot = [s for s in res.steps if s.t > 0.5 + 1e-12]
    errP = max(np.abs(s.gauss["P"] - rotation(0.5 * np.pi * (2 * s.t - 1)) @ PU).max() for s in rot) / np.abs(PU).max()
    errS = (
        max(
            np.abs(
                s.sigma_avg - rotation(0.5 * np.pi * (2 * s.t - 1)) @ sU @ rotation(0.5 * np.pi * (2 * s.t - 1)).T
            ).max()
            for s in rot
        )
        / np.abs(sU).max()
    )
    w_stretch = _work(res.steps, 0.0, 0.5)  # from the first converged step (the first increment is missing)
    first = res.steps[0]
    w_stretch += 0.5 * float(np.sum(first.f_b * first.u_b))  # from t = 0 (zero force) to the first step
    w_rot = _work(res.steps, 0.5, 1.0)
    ev = [np.linalg.eigvalsh(0.5 * (s.sigma_avg + s.sigma_avg.T)) for s in rot]
    return res, {
        "P_rel_err": errP,
        "sigma_rel_err": errS,
        "W_rotation_over_psiA": abs(w_rot) / psi,
        "W_stretch_over_psiA": w_stretch / psi,
        "principal_spread_rel": float(np.ptp(np.array(ev), axis=0).max() / np.abs(sU).max()),
    }


def _rve(quick):
    p = base_params(max_steps=20_000, strain_per_step=1e-4)
    st = tiny_packing(40 if quick else 100, p)
    s0 = st.sigma.copy()
    mesh = rectangle(1.0, 1.0, 2, 2, "quad4")
    with rve_material(st, p, 16, tangent="contact-network") as mat:
        res, _ = _run(mesh, mat, _program(np.eye(2)), NewtonSettings(rtol=1e-3, atol=1e-3, max_iter=10), 0.1)
    rot = [s for s in res.steps if s.t > 0.5 + 1e-12]
    err = (
        max(
            np.abs(
                s.sigma_avg - rotation(0.5 * np.pi * (2 * s.t - 1)) @ s0 @ rotation(0.5 * np.pi * (2 * s.t - 1)).T
            ).max()
            for s in rot
        )
        / np.abs(s0).max()
    )
    w_rot = _work(res.steps, 0.5, 1.0)
    p0 = -0.5 * np.trace(s0)
    # work scale: p0 over a volumetric strain of 1e-3 on the unit area [J/m]
    return res, {
        "sigma_rel_err": err,
        "W_rotation_J_per_m": w_rot,
        "W_scale_J_per_m": p0 * 1e-3,
        "sigma0_Pa": s0,
        "sigma_end_Pa": res.steps[-1].sigma_avg if res.steps else None,
    }


def case_rotation(quick: bool = True) -> dict:
    t0 = time.perf_counter()
    res_a, ma = _analytic(quick)
    res_r, mr = _rve(quick)
    observed = {
        "analytic: completed": res_a.completed,
        "rve: completed": res_r.completed,
        "no_nan_inf": all_finite([[s.u, s.P_avg, s.gauss["P"]] for s in res_a.steps + res_r.steps]),
    }
    margins = {"analytic": ma, "rve": mr, "rve_steps": len(res_r.steps), "wall_s": time.perf_counter() - t0}
    return result("rotation", observed, margins)
