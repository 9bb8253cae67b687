r"""Mesh objectivity with RVEs (issue 25 point 4): the two-scale beam on two meshes, coupled volume.

The beam of ``scenes/beam-two-scale.toml`` (bonded concrete RVEs, adaptive activation, explicit bond
breaking, CMOD control, half model) run to the study's stop rule (the load below 30 % of its peak)
on two meshes whose process-zone band has Q4 elements of size h = 1.5 and 3 mm. Under the
coupled-volume rule (``macro.material.regularization``) each Gauss point's RVE cell is the area it
represents, s = h/2 (0.75 and 1.5 mm): the same grains (0.075-0.3 mm), 4x the discs per cell on the
coarse mesh, 1/4 of its Gauss points. ``local`` runs the coarse mesh with the fine mesh's 0.75 mm
cell at every point (no regularization: the control that shows what the rule does).

**The notch is 6 mm wide here, not the paper's 3 mm.** A band element must divide the notch's
half-width (:class:`~femdem_macro.fe.beam_mesh.BeamGeometry`) and the coupled cell must stay
>= 2.2 d_max (:data:`~femdem_macro.fe.coupled_volume.MIN_CELL_OVER_DMAX`): with the 3 mm notch and
0.3 mm grains h = 1.5 mm is the only band element, and a second mesh (h = 0.75 mm) needs grains
<= 0.17 mm on both meshes (about 3x the discs of each run). With a 6 mm notch h = 1.5 and 3 mm both
fit at the scene's grains and cost.

Each pair of runs is compared to the CMOD where the shorter one stopped
(:func:`femdem_studies.beam.objectivity.compare`: peak within 5 %, dissipated energy D = W - Psi
within 10 %, the issue's criteria); the record also holds each run's curve, energies, zone, cost and
its RVE cell's uniaxial tension (E, f_t: the cell size's own effect on the peak)::

    nice -n 3 python -m femdem_studies.beam.objectivity_rve --local --workers 1   # 42 + 58 + 19 min
    python -m femdem_studies.beam.objectivity_rve --docs --reuse --local --seeds 8 --peak-seeds 1,2,3,4,5,6,7,8
    python -m femdem_studies.beam.objectivity_rve --quick                         # into out/ (not timed)

(wall times of the record's runs with 1 DEM worker each, two to four runs at a time on 2 cores: h = 3 mm,
1.5 mm and the local control; the peak ensemble's 14 runs past their peaks took 2-15 min each, the cells'
tension 25 s for all 16.)

Lengths in m, loads in N, energies in J.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from femdem_macro.run_record import write_study_json
from femdem_macro.scene_problem import build_mesh, coupled_volume_scene
from femdem_protocol.scene import parse_scene, scene_hash

from ..figures import save_figure
from ..paths import output_dirs
from ..reproduce.beam import (
    QUICK_STOP_FRACTION,
    REMOVE,
    STOP_FRACTION,
    beam_scene,
    run_beam,
    rve_tension,
    study_record,
)
from .objectivity import CRITERIA, compare

__all__ = [
    "NOTCH_WIDTH",
    "MESHES",
    "LOCAL_CELL",
    "scene_for",
    "run_entry",
    "objectivity_rve",
    "peak_ensemble",
    "peak_vs_cell",
    "cell_tension_ensemble",
    "plot",
    "main",
]

#: the notch width of this study (m): 6 mm so that h = 3 mm divides its half-width
NOTCH_WIDTH = 0.006
#: the band's element sizes (m)
MESHES = (0.003, 0.0015)
#: the study's runs: (h, rule)
CASES: tuple[tuple[float, str], ...] = tuple((h, "coupled-volume") for h in MESHES)
#: the RVE cell side of the ``local`` control (m): the fine mesh's coupled cell at every point
LOCAL_CELL = 0.00075
#: a peak-ensemble run stops at its first step past the peak below this fraction of it
PEAK_STOP_FRACTION = 0.9
RESULT = "beam-objectivity-rve-{date}.json"
FIGURE = "beam-objectivity-rve.png"


def scene_for(h: float, rule: str = "coupled-volume", quick: bool = False) -> dict[str, Any]:
    """The beam scene with band elements of size ``h`` (m) and the study's notch; ``rule`` "local":
    no regularization, ``material.cell_size`` = :data:`LOCAL_CELL` at every Gauss point."""
    over: dict[str, Any] = {"macro.mesh.h": h, "macro.mesh.notch_width": NOTCH_WIDTH}
    if quick:  # the quick beam's 6 mm band would be the notch itself: the full scene's 12 mm band and zone
        over |= {"macro.mesh.zone_width": 0.012, "macro.material.regularization.zone": [0.154, 0.008, 0.160, 0.080]}
    if rule == "local":
        over |= {"macro.material.regularization": REMOVE, "material.cell_size": LOCAL_CELL}
    elif rule != "coupled-volume":
        raise ValueError(f"rule: 'coupled-volume' or 'local', got {rule!r}")
    return beam_scene(quick, over)


def _run_dir(root: Path, h: float, rule: str) -> Path:
    return root / f"{rule}-h{h * 1e3:g}mm"


def _cell(scene_dict: dict[str, Any], h: float) -> float:
    """The run's RVE cell side (m): h/2 under the coupled volume (2x2 Q4 points), else the scene's."""
    return float(scene_dict["material"].get("cell_size") or 0.5 * h)


def run_entry(scene_dict: dict[str, Any], h: float, rule: str, run: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """One run's entry: the shape :func:`femdem_studies.beam.objectivity.compare` takes (``rule``,
    ``h``, ``control`` "cmod", ``curve`` with load, deflection, cmod and stored_energy from 0, and
    ``to_cmod_m``) plus the beam study's record of it (:func:`~femdem_studies.reproduce.beam.study_record`:
    energies, zone, cost)."""
    doc = study_record(scene_dict, run, run_dir, quick=False)
    c, e = doc["curves"], doc["energy"]
    curve = {
        "load": [0.0, *c["load_N"]],
        "deflection": [0.0, *c["deflection_m"]],
        "cmod": [0.0, *c["cmod_m"]],
        "stored_energy": [0.0, *e["stored_J"]],
    }
    return {
        "rule": rule,
        "h": h,
        "cell_m": _cell(scene_dict, h),
        "control": "cmod",
        "curve": curve,
        "to_cmod_m": curve["cmod"][-1],
        "peak": doc["peak"],
        "last": doc["last"],
        "stop": doc["stop"],
        "work_J": e["work_J"][-1],
        "dissipated_J": e["dissipated_J"][-1],
        "wall_s": doc["wall_s"],
        "core_seconds": doc["core_seconds"],
        "totals": doc["totals"],
        "mesh": doc["mesh"],
        "zone": {"appears": doc["zone"]["appears"], "at_peak": doc["zone"]["at_peak"], "at_end": doc["zone"]["at_end"]},
        "scene": scene_dict,
        "run_dir": str(run_dir),
    }


def _same_scene(run_dir: Path, scene_dict: dict[str, Any]) -> bool:
    """Whether the run in ``run_dir`` was made with ``scene_dict`` (its manifest's scene hash)."""
    ran = json.loads((run_dir / "manifest.json").read_text())["scene_hash"]
    return bool(scene_hash(parse_scene(scene_dict, "beam scene")) == ran)


def _load_run(run_dir: Path) -> dict[str, Any]:
    """The run in ``run_dir`` as :func:`run_beam` answers: its steps and its study-stop.json, or for a run
    ended by hand before its stop rule (no study-stop.json) its committed steps, the wall time to the
    last of them and no core seconds."""
    man = json.loads((run_dir / "manifest.json").read_text())
    done = max(
        (run_dir / n for n in ("results.json", "progress.json") if (run_dir / n).exists()),
        key=lambda f: f.stat().st_mtime,
    )
    steps = json.loads(done.read_text())["steps"]
    if (run_dir / "study-stop.json").exists():
        st = json.loads((run_dir / "study-stop.json").read_text())
    else:
        started = dt.datetime.fromisoformat(man["started"]).timestamp()
        st = {
            "stop": {"reason": "ended by hand before the stop rule", "step": steps[-1]["step"]},
            "wall_s": (run_dir / "progress.json").stat().st_mtime - started,
            "core_s": None,
        }
    return {
        "steps": steps,
        "stop": st["stop"],
        "wall_s": st["wall_s"],
        "core_s": st.get("core_s"),
        "summary": man.get("summary"),
    }


def objectivity_rve(
    out_root: Path,
    *,
    cases: tuple[tuple[float, str], ...] = CASES,
    quick: bool = False,
    workers: int = 0,
    reuse: bool | str = False,
) -> dict[str, Any]:
    """Run every (h, rule) of ``cases`` into ``out_root`` (with ``reuse``, read a run that finished there
    instead, refusing one made with another scene; ``"partial"``: also one ended by hand, with its
    committed steps) and compare them (module docstring). Returns the record."""
    runs = []
    for h, rule in cases:
        scene_dict = scene_for(h, rule, quick)
        run_dir = _run_dir(out_root, h, rule)
        ended = (run_dir / "study-stop.json").exists() or (reuse == "partial" and (run_dir / "manifest.json").exists())
        if reuse and ended:
            if not _same_scene(run_dir, scene_dict):
                raise ValueError(
                    f"--reuse: the run in {run_dir} was made with another scene than scene_for({h}, {rule!r})"
                )
            run = _load_run(run_dir)
        else:
            run = run_beam(
                scene_dict, run_dir, workers=workers, stop_fraction=QUICK_STOP_FRACTION if quick else STOP_FRACTION
            )
        entry = run_entry(scene_dict, h, rule, run, run_dir)
        runs.append(entry)
        print(
            f"{rule} h = {h * 1e3:g} mm (cell {entry['cell_m'] * 1e3:g} mm): peak {entry['peak']['load_N']:.1f} N at "
            f"CMOD {entry['peak']['cmod_m'] * 1e6:.2f} um, end {entry['last']['load_over_peak']:.3f} of it at "
            f"{entry['to_cmod_m'] * 1e6:.2f} um, D {entry['dissipated_J'] * 1e3:.3f} mJ, {entry['wall_s']:.0f} s",
            flush=True,
        )
    fine = [r for r in runs if r["rule"] == "coupled-volume" and r["cell_m"] == LOCAL_CELL]
    if fine and any(r["rule"] == "local" for r in runs):
        # the local control's finer mesh is the coupled-volume fine run: the same cell, packing and scene
        runs.append(fine[0] | {"rule": "local", "same_run_as": "coupled-volume h = %g mm" % (fine[0]["h"] * 1e3)})
    return {
        "study": "beam-objectivity-rve",
        "what": "the two-scale beam on two meshes under the coupled volume (issue 25 point 4)",
        "notch_width_m": NOTCH_WIDTH,
        "quick": quick,
        "workers": workers,
        "criteria": CRITERIA,
        "runs": runs,
        "comparison": compare(runs),
        "started": min(json.loads((Path(r["run_dir"]) / "manifest.json").read_text())["started"] for r in runs),
        "versions": json.loads((Path(runs[0]["run_dir"]) / "manifest.json").read_text()).get("versions"),
    }


def peak_ensemble(
    out_root: Path,
    seeds: tuple[int, ...],
    *,
    meshes: tuple[float, ...] = MESHES,
    workers: int = 1,
    main_runs: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The peak load of each mesh under the coupled volume for each packing seed of ``seeds``: each run
    stops at its first step past the peak with the load below :data:`PEAK_STOP_FRACTION` of it (a run
    already ended in its folder with the same scene is read, not repeated); ``main_runs``' seed-1 runs
    (the study's) count for seed 1. Per mesh the peaks, their mean, standard deviation and range;
    the fine mean over the coarse mean minus 1 with its standard error (independent seeds, first
    order), whether it lies within the issue's 5 % and whether its 95 % interval does."""
    per_mesh = []
    for h in meshes:
        rows = []
        for seed in seeds:
            main = [
                r for r in main_runs or [] if r["rule"] == "coupled-volume" and r["h"] == h and not r.get("same_run_as")
            ]
            if seed == 1 and main:
                r = main[0]
                P = np.asarray(r["curve"]["load"])
                k = int(np.argmax(P))
                rows.append(
                    {"seed": 1, "peak_N": float(P[k]), "cmod_at_peak_m": r["curve"]["cmod"][k], "run_dir": r["run_dir"]}
                )
                continue
            d = scene_for(h)
            d["material"] = dict(d["material"]) | {"seed": seed}
            run_dir = out_root / f"peak-h{h * 1e3:g}mm-seed{seed}"
            done = (run_dir / "study-stop.json").exists() and _same_scene(run_dir, d)
            run = (
                _load_run(run_dir) if done else run_beam(d, run_dir, workers=workers, stop_fraction=PEAK_STOP_FRACTION)
            )
            P = np.array([st["load"] for st in run["steps"]])
            k = int(np.argmax(P))
            rows.append(
                {
                    "seed": seed,
                    "peak_N": float(P[k]),
                    "cmod_at_peak_m": float(run["steps"][k]["cmod"]),
                    "past_peak": run["stop"]["reason"].startswith("load below"),
                    "steps": len(run["steps"]),
                    "wall_s": run["wall_s"],
                    "run_dir": str(run_dir),
                }
            )
            print(
                f"peak h = {h * 1e3:g} mm seed {seed}: {P[k]:.1f} N at {rows[-1]['cmod_at_peak_m'] * 1e6:.2f} um",
                flush=True,
            )
        v = np.array([r["peak_N"] for r in rows])
        stats = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else None}
        per_mesh.append(
            {"h": h, "cell_m": 0.5 * h, "per_seed": rows, **stats, "min": float(v.min()), "max": float(v.max())}
        )
    coarse, fine = per_mesh[0], per_mesh[-1]
    n_c, n_f = len(coarse["per_seed"]), len(fine["per_seed"])
    ratio = fine["mean"] / coarse["mean"]
    se = None
    if n_c > 1 and n_f > 1:  # the standard error of a ratio of two independent means, first order
        se = ratio * float(
            np.hypot(fine["std"] / fine["mean"] / np.sqrt(n_f), coarse["std"] / coarse["mean"] / np.sqrt(n_c))
        )
    return {
        "seeds": list(seeds),
        "stop_fraction": PEAK_STOP_FRACTION,
        "meshes": per_mesh,
        "mean_peak_rel_diff": ratio - 1,
        "standard_error": se,
        "within_5pc": bool(abs(ratio - 1) <= CRITERIA["peak"]),
        # the 95 % interval of the difference (normal, first order) and whether all of it lies within 5 %
        "interval_95": None if se is None else [ratio - 1 - 1.96 * se, ratio - 1 + 1.96 * se],
        "interval_within_5pc": None if se is None else bool(abs(ratio - 1) + 1.96 * se <= CRITERIA["peak"]),
    }


def peak_vs_cell(peaks: dict[str, Any], tension: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per mesh, the Pearson correlation across packing seeds of the beam's peak with its cell's f_t
    and E (the seeds both ensembles hold)."""
    out = []
    for m in peaks["meshes"]:
        cell = next(t for t in tension if abs(t["cell_m"] - m["cell_m"]) < 1e-12)
        by_seed = {r["seed"]: r for r in cell["per_seed"]}
        rows = [(r["peak_N"], by_seed[r["seed"]]) for r in m["per_seed"] if r["seed"] in by_seed]
        P = np.array([p for p, _ in rows])
        ft = np.array([t["f_t_Pa"] for _, t in rows])
        E = np.array([t["E_Pa"] for _, t in rows])
        out.append(
            {
                "h": m["h"],
                "cell_m": m["cell_m"],
                "seeds": [t["seed"] for _, t in rows],
                "r_peak_f_t": float(np.corrcoef(P, ft)[0, 1]),
                "r_peak_E": float(np.corrcoef(P, E)[0, 1]),
            }
        )
    return out


def cell_tension_ensemble(cells: tuple[float, ...], seeds: range, out_root: Path, quick: bool = False) -> list[dict]:
    """Uniaxial tension (:func:`~femdem_studies.reproduce.beam.rve_tension`) of the beam's RVE at each cell
    side of ``cells`` (m) for each seed: E, f_t and the strain at it per packing, and per cell their
    mean, standard deviation and range (a beam uses one packing, seed 1: the spread says how much of
    a difference between two meshes one realization of the cell can make)."""
    rows = []
    for cell in cells:
        per_seed = []
        for seed in seeds:
            d = scene_for(2 * cell, quick=quick)
            d["material"] = dict(d["material"]) | {"seed": seed}
            folder = out_root / f"tension-cell{cell * 1e3:g}mm-seed{seed}"
            inputs = {"material": d["material"], "physics": d["physics"], "cell_m": cell}
            done = folder / "tension.json"  # a run already made with these inputs is read, not repeated
            if done.exists() and json.loads(done.read_text())["inputs"] == inputs:
                t = json.loads(done.read_text())["result"]
            else:
                t = rve_tension(d, cell, folder)
                done.write_text(json.dumps({"inputs": inputs, "result": t}) + "\n")
            per_seed.append({"seed": seed, **t})
        stats = {}
        for k in ("E_Pa", "f_t_Pa", "strain_at_peak"):
            v = np.array([r[k] for r in per_seed])
            stats[k] = {
                "mean": float(v.mean()),
                "std": float(v.std(ddof=1)),
                "min": float(v.min()),
                "max": float(v.max()),
            }
        rows.append({"cell_m": cell, "seeds": list(seeds), "per_seed": per_seed, "stats": stats})
    return rows


def plot(record: dict[str, Any], path: Path, reference: dict[str, Any] | None = None) -> Path:
    """P-CMOD and D-CMOD of every run (``reference``: a beam record of the paper's 3 mm notch, dashed): ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ens = record.get("peak_ensemble")
    fig, axes = plt.subplots(1, 3 if ens else 2, figsize=(12.5 if ens else 9.0, 3.6))
    a1, a2 = axes[0], axes[1]
    for r in record["runs"]:
        if r.get("same_run_as"):  # the local control's fine mesh: drawn as its coupled-volume run
            continue
        c = r["curve"]
        cmod = np.asarray(c["cmod"]) * 1e6
        P = np.asarray(c["load"])
        d = np.asarray(c["deflection"])
        W = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(d))])
        label = f"{r['rule']}, h = {r['h'] * 1e3:g} mm, cell {r['cell_m'] * 1e3:g} mm"
        a1.plot(cmod, P, label=label)
        a2.plot(cmod, (W - np.asarray(c["stored_energy"])) * 1e3, label=label)
    if reference is not None:
        c = reference["curves"]
        a1.plot(np.asarray(c["cmod_m"]) * 1e6, c["load_N"], "k--", lw=0.9, label="3 mm notch, h = 1.5 mm (the scene)")
        a2.plot(np.asarray(c["cmod_m"]) * 1e6, np.asarray(reference["energy"]["dissipated_J"]) * 1e3, "k--", lw=0.9)
    if ens:
        a3 = axes[2]
        for i, m in enumerate(ens["meshes"]):
            peaks = [r["peak_N"] for r in m["per_seed"]]
            a3.plot(np.full(len(peaks), i) + np.linspace(-0.08, 0.08, len(peaks)), peaks, "o", ms=4)
            a3.errorbar(i + 0.25, m["mean"], yerr=m["std"], fmt="ks", ms=4, capsize=3)
        a3.set_xticks(range(len(ens["meshes"])))
        a3.set_xticklabels([f"h = {m['h'] * 1e3:g} mm\ncell {m['cell_m'] * 1e3:g} mm" for m in ens["meshes"]])
        a3.set_xlim(-0.5, len(ens["meshes"]) - 0.5)
        a3.set_ylabel("peak load [N] per packing seed")
        a3.set_title(f"mean ± sd, seeds {ens['seeds'][0]}–{ens['seeds'][-1]}", fontsize=8)
        a3.grid(alpha=0.3)
    a1.set_xlabel("CMOD [µm]")
    a1.set_ylabel("load P [N]")
    a2.set_xlabel("CMOD [µm]")
    a2.set_ylabel("dissipated energy D = W − Ψ [mJ]")
    a1.legend(fontsize=7)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle(f"two-scale beam, notch {record['notch_width_m'] * 1e3:g} mm wide: two meshes", fontsize=9)
    return save_figure(fig, path)


def _count(text: str) -> int:
    """A whole number >= 0 (argparse type)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"a whole number >= 0, got {n}")
    return n


def _seed_list(text: str) -> tuple[int, ...]:
    """Comma-separated packing seeds >= 1, each once (argparse type)."""
    try:
        seeds = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated whole numbers, e.g. 1,2,3, got {text!r}") from None
    if min(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds >= 1, each once, got {text!r}")
    return seeds


def _case(text: str) -> tuple[float, str]:
    """``H_MM:RULE`` as (h in m, rule), checked against the study's scene and its mesh (argparse type)."""
    h_mm, _, rule = text.partition(":")
    try:
        h = float(h_mm) / 1000
    except ValueError:
        raise argparse.ArgumentTypeError(f"H_MM:RULE with H_MM the band element in mm, got {text!r}") from None
    if not np.isfinite(h) or h <= 0:
        raise argparse.ArgumentTypeError(f"the band element must be > 0 mm, got {text!r}")
    try:
        scene = parse_scene(scene_for(h, rule), "beam scene")
        coupled_volume_scene(scene, build_mesh(scene))  # the mesh, and the coupled cell >= 2.2 d_max
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc}") from None
    return h, rule


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick beam's settings (coarse outer mesh, 200 DEM steps)")
    ap.add_argument("--local", action="store_true", help="also the coarse mesh with the fine mesh's cell (no rule)")
    ap.add_argument("--workers", type=_count, default=0, help="DEM worker processes per run (0: in the driver)")
    ap.add_argument("--reuse", action="store_true", help="take a run that finished in the run folder")
    ap.add_argument("--partial", action="store_true", help="with --reuse: also runs ended by hand (their steps)")
    ap.add_argument(
        "--case", action="append", type=_case, default=[], metavar="H_MM:RULE", help="only these runs (e.g. 3:local)"
    )
    ap.add_argument("--runs", type=Path, default=None, help="run folder (default out/beam-objectivity-rve/runs)")
    ap.add_argument("--out", type=Path, default=None, help="results folder (default out/beam-objectivity-rve)")
    ap.add_argument("--docs", action="store_true", help="write bench/results and docs/figures")
    ap.add_argument("--seeds", type=_count, default=0, help="also the cells' tension for seeds 1..N")
    ap.add_argument(
        "--peak-seeds", type=_seed_list, default=(), metavar="LIST", help="the peak of both meshes per seed, e.g. 1,2,3"
    )
    ap.add_argument("--reference", type=Path, default=None, help="a beam record (3 mm notch) for the figure")
    a = ap.parse_args(argv)
    dirs = output_dirs("beam-objectivity-rve", a.out, a.docs)
    cases = CASES + (((MESHES[0], "local"),) if a.local else ())
    if a.case:
        cases = tuple(a.case)
    runs_root = a.runs or Path("out") / "beam-objectivity-rve" / ("runs-quick" if a.quick else "runs")
    reuse: bool | str = "partial" if a.reuse and a.partial else a.reuse
    record = objectivity_rve(runs_root, cases=cases, quick=a.quick, workers=a.workers, reuse=reuse)
    if a.seeds:
        cells = tuple(sorted({r["cell_m"] for r in record["runs"]}))
        record["cell_tension_ensemble"] = cell_tension_ensemble(cells, range(1, a.seeds + 1), runs_root, a.quick)
    args = argv if argv is not None else sys.argv[1:]
    if a.peak_seeds:
        record["peak_ensemble"] = peak_ensemble(
            runs_root, a.peak_seeds, workers=max(a.workers, 1), main_runs=record["runs"]
        )
    if a.peak_seeds and a.seeds:
        record["peak_vs_cell"] = peak_vs_cell(record["peak_ensemble"], record["cell_tension_ensemble"])
    record["command"] = "python -m femdem_studies.beam.objectivity_rve " + " ".join(args)
    name = RESULT.format(date=record["started"][:10]).replace(".json", "-quick.json" if a.quick else ".json")
    path = dirs.results / name
    write_study_json(path, record)
    ref = json.loads(a.reference.read_text()) if a.reference else None
    print(plot(record, dirs.figures / FIGURE.replace(".png", "-quick.png" if a.quick else ".png"), ref))
    for c in record["comparison"]:
        print(
            f"{c['rule']}: h {c['h_coarse'] * 1e3:g} -> {c['h_fine'] * 1e3:g} mm "
            f"to CMOD {c['to_cmod_m'] * 1e6:.2f} um: peak {100 * c['peak_rel_diff']:+.2f} %, "
            f"D {100 * c['dissipated_rel_diff']:+.2f} %"
        )
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
