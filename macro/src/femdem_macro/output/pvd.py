"""ParaView ``.pvd`` collection files: an index of VTU files against time, rewritten atomically."""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

__all__ = ["PvdSeries"]


class PvdSeries:
    """A time series of VTU files; ``add`` appends an entry and rewrites the index.

    Parameters
    ----------
    path : Path
        The ``.pvd`` file; the VTU files are referenced relative to its folder.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.entries: list[tuple[float, str]] = []

    def add(self, time: float, vtu: Path) -> None:
        """Register ``vtu`` at pseudo-time ``time`` and rewrite the ``.pvd`` file."""
        rel = os.path.relpath(Path(vtu), self.path.parent)
        self.entries.append((float(time), rel))
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                 "  <Collection>"]
        lines += [f'    <DataSet timestep="{t:.10g}" group="" part="0" file={quoteattr(f)}/>' for t, f in self.entries]
        lines += ["  </Collection>", "</VTKFile>", ""]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("\n".join(lines), encoding="utf-8")
        os.replace(tmp, self.path)
