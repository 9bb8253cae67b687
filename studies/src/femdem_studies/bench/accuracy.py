"""``femdem bench accuracy``: what accuracy costs in time (issue 8).

Every setting of :func:`femdem_studies.accuracy.plan.study_plan` is run once through
:func:`femdem_macro.runner.execute` (in this process, ``workers=0``, unless told otherwise: one core,
no service in the measurement), its curve compared with the case's reference run and its cost
recorded: wall time, core-seconds (CPU time of this process and of its finished child processes),
DEM steps, RVE jobs and the run's own cost breakdown (DEM, transport, store, FE, idle). Writes

* ``<results_dir>/accuracy-<date>.json`` (``accuracy-quick-<date>.json`` for ``--quick``; default
  ``out/accuracy-<size>``, ``femdem bench accuracy --docs``: ``bench/results``), rewritten after every run
  so that an interrupted study keeps what ran;
* the Pareto figure and the generated table: ``accuracy-pareto.png`` and ``accuracy.md`` in
  ``out/accuracy-<size>``, or with ``docs`` ``docs/figures/accuracy-pareto.png`` and the generated part
  of ``docs/accuracy.md``.

A run whose folder already holds the measurement of the same scene (same scene hash) is not run
again (``reuse``), so a study can be continued.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import resource
import shutil
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

from femdem_macro.run_record import write_study_json
from femdem_macro.runner import execute
from femdem_protocol import progress
from femdem_protocol.run_files import write_json_atomic
from femdem_protocol.runs import RunCancelled
from femdem_protocol.scene import parse_scene, scene_hash
from femdem_protocol.scene.dotted import set_dotted

from ..accuracy.analysis import analyse_case
from ..accuracy.figure import plot_pareto
from ..accuracy.plan import DELETE, Case, Setting, study_plan
from ..accuracy.report import write_report
from ..paths import DOCS_FIGURES

__all__ = ["run_accuracy_bench", "scene_with", "measure"]

SCENES = Path("scenes")
MEASUREMENT = "accuracy-run.json"


def scene_with(path: Path, *layers: dict[str, Any], name: str | None = None):
    """The scene at ``path`` with the dotted-key overrides of ``layers`` applied in order (a value
    :data:`~femdem_studies.accuracy.plan.DELETE` removes the key), validated like any scene."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    for layer in layers:
        for k, v in layer.items():
            set_dotted(data, k, v, delete_marker=DELETE)
    if name:
        data["name"] = name
    return parse_scene(data, str(path))


def _cpu() -> float:
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def _truncated_curve(out_dir: Path) -> dict[str, list] | None:
    """The committed part of a stopped two-scale run's curve (``progress.json``), or None."""
    prog = out_dir / "progress.json"
    if not prog.exists():
        return None
    curve = json.loads(prog.read_text())["curve"]
    return {k: curve[k] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")}


def measure(
    scene, out_dir: Path, *, workers: int = 0, reuse: bool | str = True, max_run_s: float | None = None
) -> dict[str, Any]:
    """Run ``scene`` into ``out_dir``; its curve, completion and cost (see module doc).

    ``reuse``: True takes the folder's earlier measurement if it is of the same scene (scene hash);
    ``"any"`` takes whatever the folder holds (the folder names the setting: for assembling a study
    from measurements made while the schema gained fields, which changes every hash).
    ``max_run_s``: wall-time cap; a run stopped by it is recorded as not completed, with the curve of
    its committed steps.
    """

    out_dir = Path(out_dir)
    digest = scene_hash(scene)
    cached = out_dir / MEASUREMENT
    if reuse and cached.exists():
        old = json.loads(cached.read_text())
        if old.get("scene_hash") == digest or reuse == "any":
            old["reused"] = True
            return old
    if out_dir.exists():  # an older measurement of another scene: its store would refuse the new snapshots
        shutil.rmtree(out_dir)
    t0, c0 = time.perf_counter(), _cpu()
    rec: dict[str, Any] = {"scene_hash": digest, "completed": False, "error": None}
    cancel = threading.Event()
    timer = threading.Timer(max_run_s, cancel.set) if max_run_s else None
    if timer:
        timer.daemon = True
        timer.start()
    try:
        summary = execute(scene, out_dir, workers=workers, cancel=cancel)
    except RunCancelled as exc:
        rec["error"] = f"stopped by the study's time cap of {max_run_s:g} s ({exc})"
        rec["truncated_curve"] = _truncated_curve(out_dir)
        summary = {}
    except Exception as exc:  # a failed setting is a result of the study, not the end of it
        rec["error"] = f"{type(exc).__name__}: {exc}"
        summary = {}
    finally:
        if timer:
            timer.cancel()
    wall, core = time.perf_counter() - t0, _cpu() - c0
    res_path = out_dir / "results.json"
    doc = json.loads(res_path.read_text()) if res_path.exists() and not rec["error"] else {}
    steps = doc.get("steps") or []
    breakdown = {
        k: float(sum((s.get("cost") or {}).get(k, 0.0) for s in steps))
        for k in ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")
    }
    two = scene.kind == "two-scale"
    rec.update(
        completed=bool(summary.get("completed", False)) and not rec["error"],
        stop=summary.get("stop"),
        curve=(
            {k: doc["curve"][k] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")}
            if doc
            else rec.pop("truncated_curve", None)
        ),
        cost={
            "wall_s": wall,
            "core_s": core,
            "dem_steps": int(summary.get("dem_steps") or 0),
            "rve_jobs": int(summary.get("rve_jobs") or 0) if two else 1,
            "macro_steps": len(steps) if two else 0,
            "newton_iterations": int(summary.get("newton_iterations") or 0),
            "fe_fraction": summary.get("fe_fraction"),
            "breakdown": breakdown if two else None,
            "preparation_s": summary.get("preparation_s"),
        },
    )
    if scene.kind == "dem" and summary:
        rec["inertial_number"] = _inertial_number(scene, summary)
    write_json_atomic(cached, rec)
    return rec


def _inertial_number(scene, summary: dict[str, Any]) -> float | None:
    """I = γ̇ d sqrt(ρ / p) of the axial loading: γ̇ = strain per step / dt, d the r.m.s. diameter
    of the RVE (from its solid fraction, cell size and grain count), p = σ0."""
    prep, dt = summary.get("preparation") or {}, summary.get("dt")
    try:
        area = float(prep["cell_size"]) ** 2
        d = (4.0 * float(prep["solid_fraction"]) * area / (3.141592653589793 * int(prep["n_grains"]))) ** 0.5
        rate = scene.loading.strain_per_step / float(dt)
        return float(rate * d * (scene.material.density / float(summary["sigma0"])) ** 0.5)
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None


def _warm_up(plan: list[Case], folder: Path, workers: int) -> float:
    """Run a short version of each case's base scene, unmeasured, so that no measurement pays for
    loading (or compiling) the numba kernels; returns its wall time [s]."""

    t0 = time.perf_counter()
    short = {
        "loading.axial_strain": 0.001,
        "material.n_grains": 100,
        "solver.dem.fixed_steps": 50,
        "macro.displacements.2.uy": -0.0001,
        "solver.macro.initial_increment": 1.0,
        "solver.macro.max_increment": 1.0,
        "solver.macro.tolerance": 0.5,
    }
    for case in plan:
        scene = scene_with(
            SCENES / case.scene,
            case.base,
            {
                k: v
                for k, v in short.items()
                if k.split(".")[0] in ("material", "solver")
                or (k.startswith("loading") == case.scene.startswith("biaxial-dem"))
            },
            name="accuracy-warm-up",
        )
        try:
            execute(scene, folder / case.name, workers=workers)
        except Exception:  # noqa: BLE001 - only the kernels matter here, not the answer
            pass
    return time.perf_counter() - t0


def _run_id(s: Setting) -> str:
    text = f"{s.knob}-{s.label}".lower()
    return "".join(ch if ch.isalnum() or ch in ".-" else "-" for ch in text).strip("-")[:90]


def _case_json(case: Case) -> dict[str, Any]:
    def ser(d):
        return {k: ("<delete>" if v is DELETE else v) for k, v in d.items()}

    return {
        "description": case.description,
        "scene": case.scene,
        "base": ser(case.base),
        "reference_overrides": ser(case.reference),
        "reference_is_finest": case.reference_is_finest,
        "reference": None,
        "runs": [],
    }


def run_accuracy_bench(
    size: str | None = None,
    *,
    quick: bool | None = None,
    out_root: Path | None = None,
    results_dir: Path | None = None,
    docs: bool = False,
    workers: int = 0,
    reuse: bool | str = True,
    cases: list[str] | None = None,
    on_progress=None,
    deadline: float | None = None,
    max_run_s: float | None = None,
) -> dict[str, Any]:
    """Run the study; returns it (also written to ``results_dir``, default ``out_root``).

    Parameters
    ----------
    size : 'full', 'quick' or 'tiny' (the test's version); ``quick`` = True/False is the CLI's
        spelling of 'quick'/'full'.
    out_root : folder of the runs, the figure and the table (default ``out/accuracy-<size>``).
    docs : write ``docs/figures/accuracy-pareto.png`` and the table of ``docs/accuracy.md`` (paths
        from the working directory, the repository root) instead of into ``out_root``.
    cases : names of the cases to run (default all).
    deadline : ``time.time()`` after which no new run is started (what did not run is listed
        under ``not_run``).
    max_run_s : wall-time cap of one run (see :func:`measure`).
    """

    size = size or ("quick" if quick else "full")
    out_root = Path(out_root or Path("out") / f"accuracy-{size}")
    date = _dt.date.today().isoformat()
    stem = "accuracy" if size == "full" else f"accuracy-{size}"
    path = Path(results_dir or out_root) / f"{stem}-{date}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    study: dict[str, Any] = {
        "date": date,
        "size": size,
        "command": "femdem bench accuracy" + ("" if size == "full" else f" --{size}"),
        "workers": workers,
        "cpus": os.cpu_count(),
        "load_before": os.getloadavg(),
        "partial": True,
        "error_measure": "whole-curve relative L2 error of q(ε1) against the case's reference",
        "cases": {},
        "not_run": [],
    }
    t_start = time.perf_counter()
    plan = [c for c in study_plan(size) if not cases or c.name in cases]
    will_run = size != "tiny" and (deadline is None or time.time() < deadline)
    study["warm_up_s"] = _warm_up(plan, out_root / "warm-up", workers) if will_run else 0.0
    bar = progress.current()
    if bar is not None:
        bar.set_total(sum(len(c.settings) + 1 + bool(c.reference) for c in plan))
    for case in plan:
        cj = study["cases"][case.name] = _case_json(case)
        jobs: list[tuple[str, Setting | None, dict]] = []
        if case.reference:
            jobs.append(("reference", None, case.reference))
        jobs.append(("base", Setting("base", "base (the study's defaults)", None), {}))
        jobs += [(_run_id(s), s, s.overrides) for s in case.settings]
        seen: dict[str, str] = {}
        for rid, setting, over in jobs:
            # one name per case, so that equal settings of two sweeps have equal scene hashes
            scene = scene_with(SCENES / case.scene, case.base, over, name=f"accuracy-{case.name}")
            digest = scene_hash(scene)
            entry = {
                "id": rid,
                "knob": setting.knob if setting else "reference",
                "label": setting.label if setting else "reference (every knob at its most accurate value)",
                "value": setting.value if setting else None,
                "knob_reference": bool(setting and setting.knob_reference),
                "overrides": {k: ("<delete>" if v is DELETE else v) for k, v in over.items()},
                "seed": scene.material.seed,
                "n_grains": scene.material.n_grains,
            }
            if digest in seen:  # the same scene as an earlier setting (e.g. a sweep's base value)
                progress.advance(info=f"{case.name}: {entry['label']}")
                first = next(r for r in cj["runs"] if r["id"] == seen[digest])
                keys = ("scene_hash", "completed", "curve", "cost", "stop", "error", "inertial_number")
                entry.update({k: first[k] for k in keys if k in first}, same_as=seen[digest])
                cj["runs"].append(entry)
                continue
            late = deadline is not None and time.time() > deadline
            if late and not (reuse and (out_root / case.name / rid / MEASUREMENT).exists()):
                study["not_run"].append(f"{case.name}/{rid}")
                continue
            if on_progress:
                on_progress(f"{case.name}: {entry['label']}")
            rec = measure(scene, out_root / case.name / rid, workers=workers, reuse=reuse, max_run_s=max_run_s)
            progress.advance(
                info=f"{case.name}: {entry['label']}", steps=rec["cost"]["dem_steps"] if rec.get("cost") else 0
            )
            seen[digest] = rid
            entry.update(rec)
            if rid == "reference":
                cj["reference"] = rid
            cj["runs"].append(entry)
            analyse_case(cj)
            study["wall_s"] = time.perf_counter() - t_start
            write_study_json(path, study)
        analyse_case(cj)
    study.update(
        ok=not study["not_run"],
        partial=bool(study["not_run"]),
        load_after=os.getloadavg(),
        wall_s=time.perf_counter() - t_start,
    )

    fig = DOCS_FIGURES / "accuracy-pareto.png" if docs else out_root / "accuracy-pareto.png"
    study["figure"] = str(plot_pareto(study, fig))
    doc = DOCS_FIGURES.parent / "accuracy.md" if docs else out_root / "accuracy.md"
    study["results"] = str(path)
    study["doc"] = str(write_report(study, doc))
    write_study_json(path, study)
    return study
