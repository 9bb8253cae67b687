"""Size and shape of femdem's code (issue 19, point 7): the numbers a redesign should move.

For a source tree (this checkout, or another one given with ``--root``) it counts, per package
folder (``protocol/src``, ``rve-worker/src``, ``macro/src``, ``studies/src`` when present):

* lines (all lines of the ``.py`` files) and modules;
* the largest function (lines from ``def`` to its last line) in the whole tree;
* the argument count of the DEM kernel entry points (every ``@njit``/``@numba.njit`` function
  whose name is in ``KERNEL_ENTRY_POINTS``, or that is called from a Python-level function of
  ``femdem_rve``: the names are listed in the output with their counts);
* function-local imports (``import`` statements inside a function body);
* ``duplicates`` pairs (the tool library's ``duplicates --most 200`` count) when that command
  is on PATH.

    .venv/bin/python bench/code_metrics.py [--root DIR] [--out FILE.json]

It reads files as text and runs nothing of femdem, so the same script measures an old checkout
(``git worktree add /tmp/before <rev>``) and the current one.
"""
from __future__ import annotations

import argparse
import ast
import json
import re
import shutil
import subprocess
from pathlib import Path

PACKAGES = ("protocol/src", "rve-worker/src", "macro/src", "studies/src")
#: Kernel entry points (numba functions called from Python) before and after the redesign.
KERNEL_ENTRY_POINTS = ("run_loop", "run_specimen_loop", "pair_force", "run_periodic", "run_specimen",
                       "contact_force", "step_loop", "periodic_loop", "specimen_loop")


def _is_njit(node: ast.FunctionDef) -> bool:
    for d in node.decorator_list:
        text = ast.unparse(d)
        if "njit" in text or "numba.jit" in text or text.startswith("jit"):
            return True
    return False


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def _n_args(fn: ast.FunctionDef) -> int:
    a = fn.args
    return len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)


def measure(root: Path) -> dict:
    """Metrics of the tree at ``root`` (see the module docstring)."""
    out: dict = {"root": str(root), "packages": {}, "kernel_entry_points": {}, "njit_max_args": None}
    largest = (0, "")
    local_imports = 0
    njit_max = (0, "")
    for pkg in PACKAGES:
        base = root / pkg
        if not base.is_dir():
            continue
        files = sorted(p for p in base.rglob("*.py") if "__pycache__" not in p.parts)
        lines = 0
        pkg_local = 0
        for path in files:
            text = path.read_text(encoding="utf-8")
            lines += text.count("\n")
            tree = ast.parse(text)
            rel = path.relative_to(root)
            seen_in_fn: set[int] = set()
            for fn in _functions(tree):
                length = (fn.end_lineno or fn.lineno) - fn.lineno + 1
                if length > largest[0]:
                    largest = (length, f"{rel}:{fn.lineno} {fn.name}")
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in seen_in_fn:
                        seen_in_fn.add(id(node))
                if _is_njit(fn):
                    n = _n_args(fn)
                    if n > njit_max[0]:
                        njit_max = (n, f"{rel}:{fn.lineno} {fn.name}")
                    if fn.name in KERNEL_ENTRY_POINTS:
                        out["kernel_entry_points"][f"{rel}:{fn.name}"] = n
            pkg_local += len(seen_in_fn)
        out["packages"][pkg.split("/")[0]] = {"modules": len(files), "lines": lines, "function_local_imports": pkg_local}
        local_imports += pkg_local
    out["largest_function"] = {"lines": largest[0], "where": largest[1]}
    out["njit_max_args"] = {"args": njit_max[0], "where": njit_max[1]}
    out["function_local_imports"] = local_imports
    out["duplicates_pairs"] = _duplicates(root)
    return out


def _duplicates(root: Path):
    exe = shutil.which("duplicates")
    if exe is None:
        return None
    proc = subprocess.run([exe, "--repo", str(root), "--most", "200", "--seconds", "120"],
                          capture_output=True, text=True, check=False)
    first = proc.stdout.splitlines()[0] if proc.stdout else ""
    m = re.search(r"(\d+) pairs?", first)
    return {"summary": first, "pairs": int(m.group(1)) if m else 0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    p.add_argument("--out", type=Path, default=None, help="write the metrics as JSON here")
    args = p.parse_args(argv)
    result = measure(args.root.resolve())
    text = json.dumps(result, indent=1)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
