"""ParaView output shared by the macro and the DEM runs: ``.pvd`` collection files (an index of VTU
files against time, rewritten atomically) and the atomic write of one VTU file.

This module does not import meshio: :func:`write_vtu_atomic` takes a ``meshio.Mesh`` built by the
caller (the macro and DEM VTU writers) and calls its ``write`` method.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

__all__ = ["PvdSeries", "write_vtu_atomic"]


class PvdSeries:
    """A time series of VTU files; ``add`` appends an entry and rewrites the index.

    Parameters
    ----------
    path : Path
        The ``.pvd`` file; the VTU files are referenced relative to its folder.
    """

    def __init__(self, path: Path, resume: bool = False):
        self.path = Path(path)
        self.entries: list[tuple[float, str]] = []
        if resume and self.path.exists():
            for t, f in re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', self.path.read_text(encoding="utf-8")):
                self.entries.append((float(t), f))

    def add(self, time: float, vtu: Path) -> None:
        """Register ``vtu`` at pseudo-time ``time`` and rewrite the ``.pvd`` file (a later entry for
        the same file, e.g. after a resumed run, replaces the earlier one)."""
        rel = os.path.relpath(Path(vtu), self.path.parent)
        self.entries = [e for e in self.entries if e[1] != rel]
        self.entries.append((float(time), rel))
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "  <Collection>",
        ]
        lines += [f'    <DataSet timestep="{t:.10g}" group="" part="0" file={quoteattr(f)}/>' for t, f in self.entries]
        lines += ["  </Collection>", "</VTKFile>", ""]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("\n".join(lines), encoding="utf-8")
        os.replace(tmp, self.path)


def write_vtu_atomic(mesh: Any, path: Path) -> Path:
    """Write ``mesh`` (a ``meshio.Mesh``) as binary VTU to ``path`` via a temporary file in the same
    folder and an atomic rename; returns ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.vtu")
    mesh.write(tmp, file_format="vtu", binary=True)
    os.replace(tmp, path)
    return path
