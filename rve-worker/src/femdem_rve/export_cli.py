"""``femdem export``: the discs of an RVE snapshot, a scene's RVE or specimen, or a packing file, written
as CSV, a LAMMPS data file, YADE text or a disc VTU (with the periodic cell as field data).

Registered in the entry-point group ``femdem.commands`` (``rve-worker/pyproject.toml``). Bad input
(a source that is none of these, an invalid scene, an existing ``--out`` without ``--force``)
exits 2 naming the argument or option, with nothing written; the file is written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from femdem_protocol.packing_files import FORMATS, SUFFIXES, format_packing
from femdem_protocol.run_files import write_bytes_atomic
from femdem_protocol.scene import SceneError

from .export import SourceError, packing_of_source

__all__ = ["export"]

err = Console(stderr=True)
out = Console()

_ALL = (*FORMATS, "vtu")


def _fail(message: str) -> typer.Exit:
    err.print(f"[red]error:[/] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(2)


def export(
    source: Annotated[
        Path,
        typer.Argument(
            help="An RVE snapshot (rve-initial.snapshot, a run store's objects/ file), a scene (.toml: its "
            "RVE is prepared, or its specimen for a uniaxial-platen scene) or a packing file."
        ),
    ],
    fmt: Annotated[str, typer.Option("--format", help=f"One of {', '.join(_ALL)}.")] = "csv",
    out_file: Annotated[
        Path | None,
        typer.Option("--out", help="File to write (default: SOURCE's name with the format's suffix, here)."),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace --out if it exists.")] = False,
    seed_offset: Annotated[int, typer.Option(help="For a scene: prepare with material.seed + this.")] = 0,
    rotate: Annotated[
        bool,
        typer.Option("--rotate", help="lammps: rotate into the restricted triclinic frame (old LAMMPS, fix deform)."),
    ] = False,
) -> None:
    """Export the discs (centres and radii in m) and the periodic cell of SOURCE to a packing file or a disc VTU."""
    if fmt not in _ALL:
        raise _fail(f"--format: must be one of {', '.join(_ALL)}, got {fmt!r}")
    target = out_file or Path(source.stem + (SUFFIXES.get(fmt) or ".vtu"))
    if target.exists() and not force:
        raise _fail(f"--out: {str(target)!r} exists (--force replaces it)")
    if not target.parent.is_dir():
        raise _fail(f"--out: no folder {str(target.parent)!r}")
    if not source.is_file():
        raise _fail(f"SOURCE: no such file {str(source)!r}")
    try:
        packing, what = packing_of_source(source, seed_offset)
    except SourceError as exc:
        raise _fail(f"SOURCE: {exc}") from None
    except SceneError as exc:
        for e in exc.errors:
            err.print(f"[red]invalid scene[/] {exc.source}: {e}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    if fmt == "vtu":
        from .runs.vtk import write_discs_vtu

        write_discs_vtu(target, packing.x, packing.radius, cell=packing.h)
    else:
        write_bytes_atomic(target, format_packing(packing, fmt, rotate=rotate).encode("utf-8"))
    cell = "periodic cell" if packing.h is not None else "no periodic cell"
    out.print(f"wrote {target}: {packing.n} discs of {what} ({fmt}, {cell})", highlight=False, soft_wrap=True)
