"""FE cost per Newton iteration (kinematics + assembly + sparse solve, and the acoustic tensor)
for small Q8 meshes with 2×2 Gauss points, neo-Hooke material.  Writes bench/results/fe-timing.json.

Run:  .venv/bin/python bench/fe_timing.py
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from femdem_macro.fe import (
    DisplacementBC, NewtonSettings, Problem, SteppingSettings, acoustic_minimum, fixed, rectangle, run,
)
from femdem_macro.materials import NeoHookeCompressible

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def measure(n_side: int, repeats: int = 5) -> dict:
    mesh = rectangle(1.0, 1.0, n_side, n_side, "quad8")
    bcs = fixed("bottom") + [DisplacementBC("top", 1, -0.1), DisplacementBC("top", 0, 0.05)]
    best = None
    for _ in range(repeats):
        pr = Problem(mesh, NeoHookeCompressible(1.5e6, 1.0e6), bcs, acoustic=True,
                     newton=NewtonSettings(rtol=1e-10), stepping=SteppingSettings(dt=0.1, dt_max=0.1, grow=1.0))
        t0 = time.perf_counter()
        res = run(pr)
        wall = time.perf_counter() - t0
        iters = sum(s.newton["iterations"] for s in res.steps)
        t = res.timings
        fe_iter = (t["fe_kinematics"] + t["fe_assembly"] + t["fe_solve"]) / iters
        row = {
            "elements": mesh.n_elements, "gauss_points": 4 * mesh.n_elements, "dofs": 2 * mesh.n_nodes,
            "steps": len(res.steps), "iterations": iters,
            "fe_per_iteration_s": fe_iter,
            "assembly_per_iteration_s": t["fe_assembly"] / iters,
            "solve_per_iteration_s": t["fe_solve"] / iters,
            "acoustic_per_step_s": t["fe_acoustic"] / (len(res.steps) + 1),
            "material_per_iteration_s": t["material"] / iters,
            "run_wall_s": wall,
        }
        if best is None or row["fe_per_iteration_s"] < best["fe_per_iteration_s"]:
            best = row
    return best


def main():
    # warm up numpy/scipy code paths
    acoustic_minimum(np.broadcast_to(np.eye(4).reshape(2, 2, 2, 2), (4, 2, 2, 2, 2)))
    rows = [measure(n) for n in (1, 2, 4, 8)]
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    with open(os.path.join(ROOT, "bench", "results", "fe-timing.json"), "w") as fh:
        json.dump(rows, fh, indent=1)
    print(f"{'elements':>8} {'dofs':>5} {'FE/iter ms':>10} {'asm ms':>7} {'solve ms':>8} {'acoustic/step ms':>16}")
    for r in rows:
        print(f"{r['elements']:8d} {r['dofs']:5d} {1e3 * r['fe_per_iteration_s']:10.3f} "
              f"{1e3 * r['assembly_per_iteration_s']:7.3f} {1e3 * r['solve_per_iteration_s']:8.3f} "
              f"{1e3 * r['acoustic_per_step_s']:16.3f}")


if __name__ == "__main__":
    main()
