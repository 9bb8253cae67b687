"""``femdem reproduce NAME``: regenerate the paper's studies (biaxial: §3 Fig. 2; concrete: §4)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["reproduce_cli"]


def reproduce_cli(name: str, *, quick: bool = False) -> int:
    """Run study ``name`` and print where its results and figures are; exit status for the CLI."""
    if name == "biaxial":
        from .reproduce_biaxial import reproduce_biaxial

        res = reproduce_biaxial(quick=quick)
    elif name == "concrete":
        try:
            from .reproduce_concrete import reproduce_concrete
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith("reproduce_concrete"):
                print("error: the concrete study is not available in this version (issue #7)")
                return 2
            raise
        res = reproduce_concrete(quick=quick, out_dir=Path("out") / ("reproduce-concrete" + ("-quick" if quick else "")))
    else:
        print(f"error: unknown study '{name}'")
        return 2
    for key in ("results", "figures", "doc"):
        val = res.get(key)
        if isinstance(val, list):
            for v in val:
                print(f"{key}: {v}")
        elif val:
            print(f"{key}: {val}")
    return 0 if res.get("ok", True) else 1
