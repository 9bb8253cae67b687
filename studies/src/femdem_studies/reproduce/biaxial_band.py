"""Where the frictional quarter localizes (issue 21 item 4): the Gauss points' shear strain, the
first loss of ellipticity and the band's orientation against the Mohr-Coulomb and Roscoe angles.

From a finished two-scale run folder (``results.json``): per Gauss point the accumulated shear
strain γ = |F_xx − F_yy| + |F_xy + F_yx| (engineering, of F − I: the quarter's axes are the
principal axes of the applied loading) at the end and its rate over the last quarter of the run;
the first step where the acoustic tensor's minimum over directions is ≤ 0 (loss of ellipticity),
at which Gauss point and with which direction; and the angles a shear band makes with the minor
principal stress direction (the horizontal, σ3 = σ0): Mohr-Coulomb θ_C = 45° + φ/2 with the peak
mobilised friction angle φ (sin φ = q/(q + 2σ3) at the peak), Roscoe θ_R = 45° + ψ/2 with the
dilatancy angle ψ (sin ψ = −dε_v/dγ after the peak). Angles in degrees, strains dimensionless,
stresses in Pa.

    python -m femdem_studies.reproduce.biaxial_band RUN_DIR --out DIR   (figure + JSON)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import save_figure


def gauss_points(results: dict) -> np.ndarray:
    """Reference coordinates (n_gp, 2) of the run's Gauss points, m, in the solver's order (the
    ``mesh.gauss_points`` a two-scale run records)."""
    return np.asarray(results["mesh"]["gauss_points"], dtype=float).reshape(-1, 2)


def band_facts(results: dict, sigma3: float) -> dict[str, Any]:
    """The localization facts of a run (module docstring); ``sigma3`` the lateral pressure, Pa."""
    steps = results["steps"]
    F = np.array([s["gauss"]["F"] for s in steps])  # (n_steps, n_gp, 2, 2)
    gamma = np.abs(F[..., 0, 0] - F[..., 1, 1]) + np.abs(F[..., 0, 1] + F[..., 1, 0])
    e = np.array([s["axial_strain"] for s in steps])
    q = np.array([s["deviatoric_stress"] for s in steps])
    ev = np.array([s["volumetric_strain"] for s in steps])
    k_peak = int(np.argmax(q))
    last = max(1, len(steps) * 3 // 4)
    rate = (gamma[-1] - gamma[last - 1]) / max(e[-1] - e[last - 1], 1e-12)
    first = next((s for s in steps if s.get("loss_of_ellipticity")), None)
    phi = float(np.degrees(np.arcsin(q[k_peak] / (q[k_peak] + 2.0 * sigma3))))
    # dilatancy after the peak: ε_v (contraction > 0) against the mean shear strain of the quarter
    g_mean = gamma.mean(axis=1)
    post = slice(k_peak, len(steps))
    slope = np.polyfit(g_mean[post], ev[post], 1)[0] if len(steps) - k_peak >= 3 else float("nan")
    psi = float(np.degrees(np.arcsin(np.clip(-slope, -1.0, 1.0))))
    out: dict[str, Any] = {
        "gamma_end": gamma[-1].tolist(),
        "gamma_rate_last_quarter": rate.tolist(),
        "peak": {"q_Pa": float(q[k_peak]), "axial_strain": float(e[k_peak])},
        "friction_angle_peak_deg": phi,
        "dilatancy_angle_deg": psi,
        "mohr_coulomb_angle_deg": 45.0 + phi / 2.0,
        "roscoe_angle_deg": 45.0 + psi / 2.0,
        "arthur_angle_deg": 45.0 + (phi + psi) / 4.0,
    }
    if first is not None:
        g = int(first["acoustic_min_gauss_point"])
        ang = first.get("acoustic_angle_deg")
        out["first_loss_of_ellipticity"] = {
            "step": int(first["step"]),
            "axial_strain": float(first["axial_strain"]),
            "gauss_point": g,
            "direction_deg": float(ang[g]) if isinstance(ang, list) else ang,
        }
    return out


def band_orientation(X: np.ndarray, gamma: np.ndarray, fraction: float = 0.25) -> dict[str, float]:
    """The line through the Gauss points of the largest shear strain (the top ``fraction``): its
    angle to the horizontal, degrees in [0, 180), from the principal axis of their positions
    weighted by γ. On a 2 x 2 mesh (16 points, 4 of them the top quarter) the angle is not a
    measurement of a band's orientation: it is recorded, not drawn."""
    k = max(3, int(round(fraction * gamma.size)))
    idx = np.argsort(gamma)[-k:]
    w = gamma[idx] / gamma[idx].sum()
    c = (w[:, None] * X[idx]).sum(axis=0)
    d = X[idx] - c
    C = np.einsum("g,gi,gj->ij", w, d, d)
    vals, vecs = np.linalg.eigh(C)
    v = vecs[:, int(np.argmax(vals))]
    return {"angle_deg": float(np.degrees(np.arctan2(v[1], v[0])) % 180.0), "points": idx.tolist()}


def plot_band(X: np.ndarray, facts: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gam = np.asarray(facts["gamma_end"])
    rate = np.asarray(facts["gamma_rate_last_quarter"])
    fig, axes = plt.subplots(1, 2, figsize=(9, 5.5))
    for ax, v, title in ((axes[0], gam, "shear strain γ at the end"), (axes[1], rate, "dγ/dε₁ over the last quarter")):
        sc = ax.scatter(X[:, 0] * 1e3, X[:, 1] * 1e3, c=v, s=260, cmap="magma", edgecolors="k")
        fig.colorbar(sc, ax=ax, shrink=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_title(title, fontsize=10)
    for ax in axes:
        ax.set_xlim(-3, 53)
        ax.set_ylim(-3, 103)
    fle = facts.get("first_loss_of_ellipticity") or {}
    fig.suptitle(
        f"frictional quarter; band angles to the horizontal for φ = {facts['friction_angle_peak_deg']:.1f}°, "
        f"ψ = {facts['dilatancy_angle_deg']:.1f}°: Mohr-Coulomb {facts['mohr_coulomb_angle_deg']:.0f}°, "
        f"Roscoe {facts['roscoe_angle_deg']:.0f}°, "
        f"Arthur {facts['arthur_angle_deg']:.0f}°\nfirst loss of ellipticity: step {fle.get('step')}, "
        f"ε₁ = {100 * fle.get('axial_strain', float('nan')):.2f} %, Gauss point {fle.get('gauss_point')}",
        fontsize=9,
    )
    return save_figure(fig, path, dpi=130)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="folder for biaxial-frictional-band.png and .json")
    ap.add_argument("--sigma3", type=float, default=1.0e5, help="lateral pressure [Pa]")
    a = ap.parse_args(argv)
    results = json.loads((a.run_dir / "results.json").read_text())
    X = gauss_points(results)
    facts = band_facts(results, a.sigma3)
    facts["band"] = band_orientation(X, np.asarray(facts["gamma_end"]))
    facts["run_dir"] = str(a.run_dir)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "biaxial-frictional-band.json").write_text(json.dumps(facts, indent=1))
    print(plot_band(X, facts, a.out / "biaxial-frictional-band.png"))
    print(json.dumps({k: v for k, v in facts.items() if not isinstance(v, list) and k != "band"}, indent=1))
    print("band", facts["band"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
