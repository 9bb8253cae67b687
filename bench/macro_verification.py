"""Measured accuracy of the macro FE driver (no DEM): patch tests, closed forms, rotation,
Newton rates, Lamé mesh convergence.  Writes bench/results/macro-verification.json.

Run:  .venv/bin/python bench/macro_verification.py
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np
from scipy.optimize import brentq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "macro"))

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, roller, run  # noqa: E402
from femdem_macro.materials import LinearElasticSmallStrain, NeoHookeCompressible  # noqa: E402
from macro_helpers import LAMBDA, MU, affine_bcs, convergence_rates, distorted_mesh  # noqa: E402
from test_macro_homogeneous import rotation  # noqa: E402
from test_macro_mesh_convergence import l2_error  # noqa: E402
from test_macro_newton import shear_block  # noqa: E402


def patch(element, order):
    mesh = distorted_mesh(element)
    H = np.array([[2e-3, -1e-3], [0.5e-3, -3e-3]])
    c = np.array([1e-3, -2e-3])
    res = run(Problem(mesh, LinearElasticSmallStrain(LAMBDA, MU), affine_bcs("boundary", lambda t: t * H, c),
                      quadrature_order=order, stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    e_lin = float(np.abs(res.steps[-1].u - (mesh.points @ H.T + c)).max())
    Fh = np.array([[1.25, 0.15], [-0.05, 0.85]])
    mat = NeoHookeCompressible(LAMBDA, MU)
    res = run(Problem(mesh, mat, affine_bcs("boundary", lambda t: t * (Fh - np.eye(2))), quadrature_order=order,
                      newton=NewtonSettings(rtol=1e-13, atol=1e-9), stepping=SteppingSettings(dt=0.25)))
    P = mat.stress(Fh[None], False)[0][0]
    e_P = float(np.abs(res.steps[-1].gauss["P"] - P).max() / np.abs(P).max())
    return {"u_max_abs_error_m": e_lin, "P_max_rel_error_neo_hooke": e_P}


def uniaxial(element, l1=1.4):
    mesh = rectangle(2.0, 1.0, 3, 2, element)
    bcs = roller("left", 0) + roller("bottom", 1) + [DisplacementBC("right", 0, (l1 - 1) * 2.0)]
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, newton=NewtonSettings(rtol=1e-13, atol=1e-10),
                      stepping=SteppingSettings(dt=0.2)))
    l2 = brentq(lambda l2: MU * (l2**2 - 1) + LAMBDA * np.log(l1 * l2), 0.2, 3.0, xtol=1e-15)
    P11 = MU * (l1 - 1 / l1) + LAMBDA * np.log(l1 * l2) / l1
    g = res.steps[-1].gauss
    return {"P11_rel_error": float(np.abs(g["P"][:, 0, 0] / P11 - 1).max()),
            "lambda2_abs_error": float(np.abs(g["F"][:, 1, 1] - l2).max())}


def rigid_rotation(element):
    mesh = rectangle(1.0, 1.0, 2, 2, element)
    mesh.add_set("boundary", lambda X: (X[:, 0] < 1e-9) | (X[:, 0] > 1 - 1e-9) | (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), affine_bcs("boundary", lambda t: rotation(0.5 * np.pi * t) - np.eye(2)),
                      newton=NewtonSettings(rtol=1e-12, atol=1e-6), stepping=SteppingSettings(dt=0.1, dt_max=0.1)))
    return {"max_abs_P_over_mu": float(np.abs(res.steps[-1].gauss["P"]).max() / MU)}


def newton_rates(element, order):
    res = run(shear_block(NeoHookeCompressible(LAMBDA, MU), element, order=order, dt=0.5))
    out = []
    for s in res.steps:
        r = np.array(s.newton["residuals"])
        out.append({"residuals": r.tolist(), "last_rate": float(convergence_rates(r[r > 1e-12 * MU])[-1])})
    return out


def lame_rates():
    out = {}
    for element, order, ns in (("quad4", 2, (2, 4, 8, 16)), ("quad8", 2, (2, 4, 8)), ("quad8", 3, (2, 4, 8))):
        err = np.array([l2_error(n, element, order) for n in ns])
        rate = float(np.polyfit(np.log(1.0 / np.array(ns)), np.log(err), 1)[0])
        out[f"{element}-{order}x{order}"] = {"n": list(ns), "l2_rel_error": err.tolist(), "rate": rate}
    return out


def main():
    rep = {
        "patch": {f"{e}-{o}x{o}": patch(e, o) for e, o in (("quad4", 2), ("quad8", 2), ("quad8", 3))},
        "uniaxial_neo_hooke": {e: uniaxial(e) for e in ("quad4", "quad8")},
        "rigid_rotation_90deg": {e: rigid_rotation(e) for e in ("quad4", "quad8")},
        "newton": {f"{e}-{o}x{o}": newton_rates(e, o) for e, o in (("quad4", 2), ("quad8", 2), ("quad8", 3))},
        "lame_thick_cylinder": lame_rates(),
    }
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    with open(os.path.join(ROOT, "bench", "results", "macro-verification.json"), "w") as fh:
        json.dump(rep, fh, indent=1)
    print(json.dumps({k: v for k, v in rep.items() if k != "newton"}, indent=1))
    for k, v in rep["newton"].items():
        print(k, [round(s["last_rate"], 2) for s in v], [np.array2string(np.array(s["residuals"]), precision=2) for s in v])


if __name__ == "__main__":
    main()
