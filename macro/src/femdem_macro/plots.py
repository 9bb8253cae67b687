"""The standard figures of a run, drawn with matplotlib into PNG and PDF.

Reads a results folder's ``results.json`` (written by the runner) and draws: stress–strain,
volumetric strain, Newton iterations and step size per step, the time breakdown, the
acoustic-tensor indicator over the mesh and, for cohesive scenes, the broken-bond fraction over the
mesh and against the step. ``femdem plot RESULTS`` calls :func:`plot_cli`.

Sign convention in the figures: compression positive (soil-mechanics habit), strains in %.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_results", "plot_comparison", "plot_cli"]

_COST_KEYS = ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    paths = []
    for ext in ("png", "pdf"):
        p = out_dir / f"{stem}.{ext}"
        fig.savefig(p, dpi=150 if ext == "png" else None, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def _curve_axes(curves: dict[str, dict[str, Any]], key: str, ylabel: str, scale: float, title: str):
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, c in curves.items():
        x = 100.0 * np.asarray(c["axial_strain"], dtype=float)
        y = scale * np.asarray(c[key], dtype=float)
        ax.plot(x, y, marker="." if len(x) < 60 else None, label=label)
    ax.set_xlabel("axial strain ε₁ [%]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if len(curves) > 1:
        ax.legend()
    return fig


def plot_comparison(curves: dict[str, dict[str, Any]], out_dir: Path, stem: str = "biaxial") -> list[Path]:
    """Several runs' curves on one figure each: (a) σ1−σ3 and (b) ε_v against ε1 (the paper's Fig. 2)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = _save(
        _curve_axes(curves, "deviatoric_stress", "deviatoric stress σ₁−σ₃ [kPa]", 1e-3, "(a) stress–strain"),
        out_dir,
        f"{stem}-stress-strain",
    )
    paths += _save(
        _curve_axes(
            curves, "volumetric_strain", "volumetric strain ε_v [%] (contraction > 0)", 100.0, "(b) volume change"
        ),
        out_dir,
        f"{stem}-volumetric",
    )
    return paths


def _steps_figures(steps: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    paths: list[Path] = []
    if not steps:
        return paths
    k = np.array([s["step"] for s in steps])
    fig, (ax, axr) = plt.subplots(1, 2, figsize=(11, 4))
    its = [s.get("newton_iterations", 0) for s in steps]
    ax.bar(k, its, color="tab:blue", alpha=0.7, label="Newton iterations")
    ax.set_xlabel("macro step")
    ax.set_ylabel("Newton iterations", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(k, [s.get("increment", np.nan) for s in steps], color="tab:red", marker=".", label="Δλ")
    ax2.set_ylabel("load increment Δλ [-]", color="tab:red")
    ax.set_title(f"Newton iterations (median {np.median(its):g}, max {max(its)}) and step size")
    # the residual decay of every converged step, coloured by step
    cmap = plt.get_cmap("viridis")
    for i, s in enumerate(steps):
        r = np.asarray(s.get("residuals") or [], dtype=float)
        if r.size:
            axr.semilogy(np.arange(1, r.size + 1), r, color=cmap(i / max(len(steps) - 1, 1)), lw=0.8, marker=".", ms=3)
    axr.set_xlabel("iteration")
    axr.set_ylabel("‖R_f‖ [N]")
    axr.set_title("residual decay (colour: step, early → late)")
    fig.tight_layout()
    paths += _save(fig, out_dir, "newton")

    costs = [s.get("cost") or {} for s in steps]
    if any(costs):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        bottom = np.zeros(len(steps))
        for key in _COST_KEYS:
            vals = np.array([c.get(key, 0.0) or 0.0 for c in costs])
            ax.bar(k, vals, bottom=bottom, label=key.removesuffix("_s"))
            bottom += vals
        ax.set_xlabel("macro step")
        ax.set_ylabel("wall time [s]")
        ax.set_title("time breakdown per step")
        ax.legend(fontsize=8)
        paths += _save(fig, out_dir, "time-breakdown")
    return paths


def _mesh_scatter(fig, ax, mesh: dict[str, Any], values: np.ndarray, label: str, **kw) -> None:
    """The mesh's element outlines and its Gauss points coloured by ``values`` (one per point)."""
    gp = np.asarray(mesh["gauss_points"], dtype=float)
    nodes = np.asarray(mesh["nodes"], dtype=float)
    for c in np.asarray(mesh["cells"], dtype=int):
        corner = nodes[c[: 3 if len(c) in (3, 6) else 4]]  # triangles (T3, T6) or quadrilaterals (Q4, Q8)
        ax.fill(corner[:, 0], corner[:, 1], fill=False, edgecolor="0.6", lw=0.8)
    sc = ax.scatter(gp[:, 0], gp[:, 1], c=values, s=max(8.0, min(60.0, 1500.0 / len(gp))), edgecolor="k", **kw)
    fig.colorbar(sc, ax=ax, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _acoustic_figure(results: dict[str, Any], out_dir: Path) -> list[Path]:
    mesh = results.get("mesh")
    steps = results.get("steps") or []
    last = next((s for s in reversed(steps) if s.get("acoustic_indicator") is not None), None)
    if not mesh or last is None:
        return []
    ind = np.asarray(last["acoustic_indicator"], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    ax = axes[0]
    lim = max(1e-12, float(np.nanmax(np.abs(ind))))
    _mesh_scatter(fig, ax, mesh, ind, "min det Q / det Q₀ [-]", cmap="coolwarm_r", vmin=-lim, vmax=lim)
    ax.set_title(f"acoustic indicator, step {last['step']}")
    ax = axes[1]
    ks = [s["step"] for s in steps if s.get("acoustic_indicator") is not None]
    mins = [float(np.min(s["acoustic_indicator"])) for s in steps if s.get("acoustic_indicator") is not None]
    ax.plot(ks, mins, marker=".")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("macro step")
    ax.set_ylabel("min det Q / det Q₀ at the lowest Gauss point [-]")
    ax.set_title("acoustic indicator: loss of ellipticity where < 0")
    fig.tight_layout()
    return _save(fig, out_dir, "acoustic")


def _bonds_figure(results: dict[str, Any], out_dir: Path) -> list[Path]:
    """Cohesive scenes: the broken-bond fraction over the mesh at the last step, and its mean and
    maximum over the Gauss points against the macro step (0 at step 0, the prepared RVEs)."""
    mesh = results.get("mesh")
    steps = [s for s in results.get("steps") or [] if s.get("broken_bond_fraction") is not None]
    if not mesh or not steps:
        return []
    last = steps[-1]
    frac = np.asarray(last["broken_bond_fraction"], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    _mesh_scatter(
        fig,
        axes[0],
        mesh,
        100.0 * frac,
        "broken bonds [%]",
        cmap="viridis",
        vmin=0.0,
        vmax=max(1e-9, 100.0 * float(frac.max())),
    )
    axes[0].set_title(f"broken-bond fraction, step {last['step']}")
    ax = axes[1]
    k = [0] + [s["step"] for s in steps]
    fr = [np.asarray(s["broken_bond_fraction"], dtype=float) for s in steps]
    ax.plot(k, [0.0] + [100.0 * float(f.mean()) for f in fr], marker=".", label="mean")
    ax.plot(k, [0.0] + [100.0 * float(f.max()) for f in fr], marker=".", label="max")
    ax.set_xlabel("macro step")
    ax.set_ylabel("broken bonds [%] of the prepared RVE's")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_title("bond breakage over the Gauss points")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _save(fig, out_dir, "broken-bonds")


def plot_results(results: dict[str, Any], out_dir: Path) -> list[Path]:
    """Draw every standard figure for one run's ``results`` into ``out_dir``; returns the files."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    curve = results.get("curve")
    if curve and curve.get("axial_strain"):
        paths += plot_comparison({results.get("name", "run"): curve}, out_dir, stem="curve")
    paths += _steps_figures(results.get("steps") or [], out_dir)
    paths += _acoustic_figure(results, out_dir)
    paths += _bonds_figure(results, out_dir)
    return paths


def plot_cli(results_dir: Path) -> int:
    """``femdem plot RESULTS``: exit 2 if the folder has no readable results.json."""
    from rich.console import Console

    con = Console(stderr=True)
    path = Path(results_dir) / "results.json"
    try:
        results = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        con.print(f"[red]error:[/] cannot read {path}: {exc}")
        return 2
    paths = plot_results(results, Path(results_dir) / "figures")
    for p in paths:
        print(p)
    return 0
