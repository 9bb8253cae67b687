"""``femdem reproduce NAME``: regenerate the paper's studies (biaxial: §3 Fig. 2; concrete: §4)."""

from __future__ import annotations

from pathlib import Path

from femdem_protocol.progress import command_progress

__all__ = ["reproduce_cli"]


def reproduce_cli(name: str, *, quick: bool = False) -> int:
    """Run study ``name`` under a progress bar and print where its results and figures are, then the
    summary line (steps, wall time, core-seconds); exit status for the CLI."""
    title = f"femdem reproduce {name}{' --quick' if quick else ''}"
    if name == "biaxial":
        from .reproduce_biaxial import CASES, reproduce_biaxial

        with command_progress(title, len(CASES) + 2, unit="runs") as bar:  # the cases, the 2nd DEM reference, the speed case
            res = reproduce_biaxial(quick=quick)  # advances the bar per run (reused runs count too)
            runs = res.get("runs") or {}
            if bar.done < len(runs):  # runs taken from earlier folders
                bar.advance(len(runs) - bar.done)
            bar.set_total(len(runs))
            _print_paths(res)
    elif name == "concrete":
        try:
            from .reproduce_concrete import case_count, headline, reproduce_concrete
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith("reproduce_concrete"):
                print("error: the concrete study is not available in this version (issue #7)")
                return 2
            raise
        with command_progress(title, case_count(quick), unit="specimens"):
            res = reproduce_concrete(quick=quick,
                                     out_dir=Path("out") / ("reproduce-concrete" + ("-quick" if quick else "")))
            print(headline(res))
            _print_paths(res)
    else:
        print(f"error: unknown study '{name}'")
        return 2
    return 0 if res.get("ok", True) else 1


def _print_paths(res: dict) -> None:
    for key in ("results", "figures", "doc"):
        val = res.get(key)
        if isinstance(val, list):
            for v in val:
                print(f"{key}: {v}")
        elif val:
            print(f"{key}: {val}")
