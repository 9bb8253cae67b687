"""``femdem reproduce NAME``: regenerate the paper's studies (biaxial: §3 Fig. 2; concrete: §4).

A study writes its runs, results and figures into one folder: ``out/reproduce-<name>-...`` by default,
the folder the user names (``out``), or, asked to regenerate the documentation (``docs``), its results
to the repository's ``bench/results`` and its figures to ``docs/figures`` (the runs stay under ``out/``).
"""

from __future__ import annotations

import os

from rich.console import Console

from femdem_protocol.progress import command_progress

from ..paths import output_dirs

__all__ = ["NAMES", "reproduce_cli"]

NAMES = ("biaxial", "concrete")


def reproduce_cli(name: str, *, quick: bool = False, out: str | os.PathLike | None = None, docs: bool = False) -> int:
    """Run study ``name`` under a progress bar and print where its results and figures are, then the
    summary line (steps, wall time, core-seconds); exit status for the CLI (2: bad arguments)."""
    con = Console(stderr=True)
    if name not in NAMES:
        con.print(f"[red]error:[/] unknown study '{name}' (one of {', '.join(NAMES)})")
        return 2
    tag = f"reproduce-{name}" + ("-quick" if quick else ("-full" if name == "biaxial" else ""))
    try:
        dirs = output_dirs(tag, out, docs)
    except (ValueError, FileNotFoundError) as exc:
        con.print(f"[red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    runs = None if docs else dirs.results  # the runs' folder: out/<tag> or --out
    title = f"femdem reproduce {name}{' --quick' if quick else ''}"
    # each study is imported by its own command only (numba kernels, the FE driver, matplotlib)
    if name == "biaxial":
        from .biaxial import CASES, reproduce_biaxial

        with command_progress(
            title, len(CASES) + 2, unit="runs"
        ) as bar:  # the cases, the 2nd DEM reference, the speed case
            res = reproduce_biaxial(
                quick=quick, out_root=runs, results_dir=dirs.results, figures_dir=dirs.figures
            )  # advances the bar per run (reused runs count too)
            runs_done = res.get("runs") or {}
            if bar.done < len(runs_done):  # runs taken from earlier folders
                bar.advance(len(runs_done) - bar.done)
            bar.set_total(len(runs_done))
            _print_paths(res)
    else:
        from .concrete import case_count, headline, reproduce_concrete

        with command_progress(title, case_count(quick), unit="specimens"):
            res = reproduce_concrete(quick=quick, out_dir=runs, results_dir=dirs.results, figures_dir=dirs.figures)
            print(headline(res))
            _print_paths(res)
    return 0 if res.get("ok", True) else 1


def _print_paths(res: dict) -> None:
    for key in ("results", "figures", "doc"):
        val = res.get(key)
        if isinstance(val, list):
            for v in val:
                print(f"{key}: {v}")
        elif val:
            print(f"{key}: {val}")
