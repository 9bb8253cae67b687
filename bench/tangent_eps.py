"""Relative error of the finite-difference tangents (forward eq. 6, central) against the exact
neo-Hookean A, for ε from 1e-9 to 1e-2.  Writes docs/figures/tangent-eps.png and
bench/results/tangent-eps.json.

Run:  .venv/bin/python bench/tangent_eps.py
"""
from __future__ import annotations

import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from femdem_macro.materials import NeoHookeCompressible, NumericalTangent  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def errors(eps_values, scheme, F, material):
    st = material.initial_state(F.shape[0])
    exact = material.evaluate(F, st).A
    return np.array([
        np.linalg.norm(NumericalTangent(material, e, scheme).evaluate(F, st).A - exact) / np.linalg.norm(exact)
        for e in eps_values
    ])


def main():
    rng = np.random.default_rng(7)
    F = np.eye(2) + 0.25 * rng.uniform(-1, 1, (20, 2, 2))
    mat = NeoHookeCompressible(1.5e6, 1.0e6)
    eps = np.logspace(-9, -2, 29)
    fwd, cen = errors(eps, "forward", F, mat), errors(eps, "central", F, mat)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(eps, fwd, "o-", label="forward (paper eq. 6, 4+1 evaluations)")
    ax.loglog(eps, cen, "s-", label="central (8+1 evaluations)")
    ax.axvline(2e-5, color="0.5", ls="--", label="ε = 2e-5 (paper)")
    ax.set_xlabel("perturbation ε")
    ax.set_ylabel("‖A_FD − A‖ / ‖A‖")
    ax.set_title("Finite-difference tangent, neo-Hooke, 20 random F")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.join(ROOT, "docs", "figures"), exist_ok=True)
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    fig.savefig(os.path.join(ROOT, "docs", "figures", "tangent-eps.png"), dpi=120)
    with open(os.path.join(ROOT, "bench", "results", "tangent-eps.json"), "w") as fh:
        json.dump({"eps": eps.tolist(), "forward": fwd.tolist(), "central": cen.tolist()}, fh, indent=1)
    k_f, k_c = np.argmin(fwd), np.argmin(cen)
    print(f"forward: min error {fwd[k_f]:.2e} at eps={eps[k_f]:.1e}; at 2e-5: "
          f"{np.interp(np.log(2e-5), np.log(eps), fwd):.2e}")
    print(f"central: min error {cen[k_c]:.2e} at eps={eps[k_c]:.1e}")


if __name__ == "__main__":
    main()
