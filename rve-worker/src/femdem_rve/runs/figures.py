"""Figures of a specimen run (``femdem run`` of a uniaxial-platen scene): stress-strain curves and
broken-bond fracture maps.  The concrete studies (femdem_studies.concrete.plots) reuse them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_curves", "plot_fracture", "pyplot", "save_figure"]


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    # imported here, on the first figure: matplotlib is an optional dependency of femdem_rve (the
    # ``runs`` extra), which its worker never needs
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, title: str | None = None) -> Path:
    """Lay out ``fig`` (with ``title`` as its super-title if given), write it to ``path`` (PNG,
    130 dpi; the folder is created) and close it; returns ``path``."""
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    pyplot().close(fig)
    return path


def plot_curves(
    curves: list[tuple[str, np.ndarray, np.ndarray]], path: Path, title: str, tension: bool = False
) -> Path:
    """Stress-strain diagram; ``curves`` = [(label, strain (R,) [-], stress (R,) [Pa])];
    tension curves are drawn with flipped signs (tension positive)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    s = -1.0 if tension else 1.0
    for label, e, sig in curves:
        ax.plot(s * np.asarray(e) * 1e3, s * np.asarray(sig) / 1e6, label=label)
    ax.set_xlabel(("tensile" if tension else "compressive") + " strain [‰]")
    ax.set_ylabel(("tensile" if tension else "compressive") + " stress [MPa]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_fracture(
    x: np.ndarray, radius: np.ndarray, bonds: np.ndarray, broken: np.ndarray, poly: np.ndarray, path: Path, title: str
) -> Path:
    """Discs drawn lightly, each broken bond as a red crack segment: centred on the bond's
    midpoint, perpendicular to its normal, of length 2 min(R1, R2) (the bond width).

    x : (n, 2) [m]; radius : (n,) [m]; bonds : (nb, 2); broken : (nb,) bool; poly : (k, 2).
    """
    plt = pyplot()
    from matplotlib.collections import EllipseCollection, LineCollection  # optional, as in pyplot()

    fig, ax = plt.subplots(figsize=(4.5, 4.5 * np.ptp(poly[:, 1]) / np.ptp(poly[:, 0]) + 0.5))
    ax.add_collection(
        EllipseCollection(
            2e3 * radius,
            2e3 * radius,
            0,
            units="xy",
            offsets=x * 1e3,
            offset_transform=ax.transData,
            facecolors="0.88",
            edgecolors="0.6",
            linewidths=0.3,
        )
    )
    b = bonds[np.asarray(broken, bool)]
    mid = 0.5 * (x[b[:, 0]] + x[b[:, 1]])
    nrm = x[b[:, 1]] - x[b[:, 0]]
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    half = np.minimum(radius[b[:, 0]], radius[b[:, 1]])[:, None] * np.column_stack([-nrm[:, 1], nrm[:, 0]])
    ax.add_collection(LineCollection(np.stack([mid - half, mid + half], axis=1) * 1e3, colors="red", linewidths=1.2))
    p = np.vstack([poly, poly[:1]]) * 1e3
    ax.plot(p[:, 0], p[:, 1], color="0.3", lw=0.6, ls="--")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(title, fontsize=9)
    return save_figure(fig, path)
