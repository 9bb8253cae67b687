"""The Pareto figure of the study: error against wall time and against core-seconds, log-log,
one marker per setting (colour = knob), the Pareto front as a line, the reference's cost as a
dotted vertical line and the scatter between seeds as a dashed horizontal line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from .analysis import PRIMARY  # noqa: E402

__all__ = ["plot_pareto"]

_COST_LABEL = {"wall_s": "wall time [s]", "core_s": "core-seconds [s]"}


def _log_ticks(axis) -> None:
    """Labels at 1, 2 and 5 times the powers of ten, written as plain numbers (0.05, 20), and no
    labels on the other minor ticks: matplotlib labels the minor ticks of a log axis spanning less
    than a decade or so, and their ``2×10⁰``-style labels overlap."""
    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_locator(LogLocator(base=10.0, subs=(3.0, 4.0, 6.0, 7.0, 8.0, 9.0)))
    axis.set_minor_formatter(NullFormatter())


def plot_pareto(study: dict[str, Any], path: Path) -> Path:
    """Draw the figure into ``path`` (PNG); returns the path."""
    cases = [(n, c) for n, c in study["cases"].items() if c["runs"]]
    fig, axes = plt.subplots(max(1, len(cases)), 2, figsize=(11, 3.8 * max(1, len(cases))), squeeze=False)
    cmap = plt.get_cmap("tab10")
    for row, (name, case) in enumerate(cases):
        knobs = sorted({r["knob"] for r in case["runs"] if r["knob"] not in ("reference",)})
        colour = {k: cmap(i % 10) for i, k in enumerate(knobs)}
        ref = next((r for r in case["runs"] if r["id"] == case.get("reference")), None)
        floor = min((v["l2_rel_mean"] for v in (case.get("scatter") or {}).values()), default=None)
        for col, cost in enumerate(("wall_s", "core_s")):
            ax = axes[row][col]
            for k in knobs:
                pts = [
                    r
                    for r in case["runs"]
                    if r["knob"] == k
                    and r.get("errors")
                    and r.get("completed")
                    and r["errors"][PRIMARY] > 0
                    and not r.get("same_as")
                ]
                if pts:
                    ax.scatter(
                        [r["cost"][cost] for r in pts],
                        [r["errors"][PRIMARY] for r in pts],
                        s=28,
                        color=colour[k],
                        label=k,
                        zorder=3,
                    )
            front = [next(r for r in case["runs"] if r["id"] == i) for i in case["pareto"].get(cost, [])]
            if front:
                ax.plot(
                    [r["cost"][cost] for r in front],
                    [r["errors"][PRIMARY] for r in front],
                    "k-",
                    lw=1,
                    label="Pareto front",
                    zorder=2,
                )
            if ref and ref.get("cost"):
                ax.axvline(ref["cost"][cost], color="grey", ls=":", lw=1, label="reference (error 0)")
            if floor:
                ax.axhline(floor, color="grey", ls="--", lw=1, label="scatter between seeds")
            ax.set_xscale("log")
            ax.set_yscale("log")
            _log_ticks(ax.xaxis)
            _log_ticks(ax.yaxis)
            ax.set_xlabel(_COST_LABEL[cost])
            ax.set_ylabel("relative L2 error of q(ε1)")
            ax.set_title(f"{name}: {case['description']}"[:80], fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
            if col == 1:
                ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m femdem_studies.accuracy.figure STUDY.json OUT.png``: redraw the figure of a
    stored study (``bench/results/accuracy-<date>.json``) without running it."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m femdem_studies.accuracy.figure", description=main.__doc__)
    parser.add_argument("study", type=Path, help="the study's JSON (femdem bench accuracy writes it)")
    parser.add_argument("out", type=Path, help="the PNG to write")
    args = parser.parse_args(argv)
    try:
        study = json.loads(args.study.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        parser.error(f"cannot read {args.study}: {exc}")
    print(plot_pareto(study, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
