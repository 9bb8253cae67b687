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


def _field_data_xml(field_data: dict[str, Any]) -> bytes:
    """A VTK ``<FieldData>`` element of float arrays (each (tuples, components) or (tuples,)), ASCII ``repr``."""
    import numpy as np

    arrays = []
    for name, value in field_data.items():
        a = np.atleast_1d(np.asarray(value, dtype=np.float64))
        a2 = a.reshape(a.shape[0], -1)
        text = " ".join(repr(float(v)) for v in a2.ravel())
        arrays.append(
            f'<DataArray type="Float64" Name={quoteattr(name)} NumberOfTuples="{a2.shape[0]}" '
            f'NumberOfComponents="{a2.shape[1]}" format="ascii">{text}</DataArray>'
        )
    return ("<FieldData>" + "".join(arrays) + "</FieldData>").encode()


def write_vtu_atomic(mesh: Any, path: Path, field_data: dict[str, Any] | None = None) -> Path:
    """Write ``mesh`` (a ``meshio.Mesh``) as binary VTU to ``path`` via a temporary file in the same
    folder and an atomic rename; returns ``path``.

    ``field_data``: arrays of the whole data set (``{name: (tuples, components) floats}``), written
    as the VTK ``<FieldData>`` of the ``UnstructuredGrid`` (meshio's VTU writer has none). ParaView
    lists them under *Field Data* in the Information panel and in the spreadsheet view
    (*Attribute: Field Data*); a Python filter reads them as ``inputs[0].FieldData[name]``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.vtu")
    mesh.write(tmp, file_format="vtu", binary=True)
    if field_data:
        blob = tmp.read_bytes()
        tag = b"<UnstructuredGrid>"
        at = blob.index(tag) + len(tag)
        tmp.write_bytes(blob[:at] + _field_data_xml(field_data) + blob[at:])
    os.replace(tmp, path)
    return path
