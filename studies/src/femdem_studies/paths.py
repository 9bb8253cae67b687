"""Where the studies write: under ``out/`` of the working directory unless the user says otherwise.

A study writes its results (JSON) and figures (PNG) into one folder the user names (``--out``), by
default ``out/<study>``.  Only when asked to regenerate the documentation (``--docs``) does it write
into the repository's ``bench/results`` and ``docs/figures``, which must then exist in the working
directory (run from the repository root).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_OUT", "DOCS_FIGURES", "DOCS_RESULTS", "OutputDirs", "output_dirs"]

DEFAULT_OUT = Path("out")
DOCS_RESULTS = Path("bench") / "results"
DOCS_FIGURES = Path("docs") / "figures"


@dataclass(frozen=True)
class OutputDirs:
    """The folders a study writes into: ``results`` (JSON files) and ``figures`` (PNG files)."""

    results: Path
    figures: Path


def output_dirs(name: str, out: str | os.PathLike | None = None, docs: bool = False) -> OutputDirs:
    """The output folders of study ``name``.

    Parameters
    ----------
    name : the study's folder under ``out/`` when ``out`` is not given (e.g. ``"bench"``).
    out : the folder the user named (results there, figures in ``out/figures``).
    docs : regenerate the documentation: ``bench/results`` and ``docs/figures`` of the working
        directory (``out`` must then be None).

    Raises
    ------
    ValueError : ``docs`` together with ``out``.
    FileNotFoundError : ``docs`` outside the repository root (no ``bench/results`` or ``docs/figures``).
    """
    if docs:
        if out is not None:
            raise ValueError("--docs writes bench/results and docs/figures: give either --docs or --out")
        missing = [str(d) for d in (DOCS_RESULTS, DOCS_FIGURES) if not d.is_dir()]
        if missing:
            raise FileNotFoundError(f"--docs: no {' or '.join(missing)} in {Path.cwd()} (run from the repository root)")
        return OutputDirs(DOCS_RESULTS, DOCS_FIGURES)
    base = Path(out) if out is not None else DEFAULT_OUT / name
    return OutputDirs(base, base / "figures")
