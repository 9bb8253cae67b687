"""Figures of the concrete studies: strength against platen velocity (paper Fig. 7) and the post-peak
curves of the softening and moment studies.  The figures of one specimen run (stress-strain curves,
fracture maps) are the library's (:mod:`femdem_rve.runs.figures`), re-exported here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from femdem_rve.runs.figures import plot_curves, plot_fracture, pyplot, save_figure

__all__ = ["plot_curves", "plot_fracture", "plot_softening", "plot_strength_velocity", "pyplot", "save_figure"]


def plot_strength_velocity(rows: dict[str, list[tuple[float, float]]], path: Path) -> Path:
    """Peak stress against platen velocity (paper Fig. 7), one marker line per mode.

    ``rows`` = {mode: [(velocity [m/s], peak stress [Pa]), ...]}; drawn in mm/s and MPa on a
    logarithmic velocity axis, each mode normalised by its slowest run on a second panel."""
    plt = pyplot()
    fig, (ax, axr) = plt.subplots(1, 2, figsize=(9, 3.8))
    for mode, pts in rows.items():
        pts = sorted(pts)
        v = np.array([p[0] for p in pts]) * 1e3
        s = np.array([p[1] for p in pts]) / 1e6
        ax.semilogx(v, s, "o-", label=mode)
        axr.semilogx(v, s / s[0], "o-", label=mode)
    ax.set_xlabel("platen velocity [mm/s]")
    ax.set_ylabel("strength [MPa]")
    ax.set_title("strength against velocity")
    axr.set_xlabel("platen velocity [mm/s]")
    axr.set_ylabel("strength / strength at the slowest velocity [-]")
    axr.set_title("relative to the slowest run")
    for a in (ax, axr):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    return save_figure(fig, path)


def plot_softening(curves: dict[str, list[tuple[str, np.ndarray, np.ndarray]]], path: Path, title: str) -> Path:
    """Two panels, compression and tension: ``curves[mode]`` = [(label, strain (R,) [-], stress (R,) [Pa])]
    (tension drawn positive), dotted lines at 0.9 and 0.3 of the first curve's peak."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, mode in zip(axes, ("compression", "tension")):
        s = -1.0 if mode == "tension" else 1.0
        for label, e, sig in curves.get(mode, []):
            ax.plot(s * np.asarray(e) * 1e3, s * np.asarray(sig) / 1e6, label=label, lw=1.2)
        if curves.get(mode):
            pk = float(np.max(np.abs(curves[mode][0][2]))) / 1e6
            for q in (0.9, 0.3):
                ax.axhline(q * pk, color="0.6", lw=0.6, ls=":")
        ax.set_xlabel(("tensile" if s < 0 else "compressive") + " strain [‰]")
        ax.set_ylabel(("tensile" if s < 0 else "compressive") + " stress [MPa]")
        ax.set_title(mode)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path, title)
