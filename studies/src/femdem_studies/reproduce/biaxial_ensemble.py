"""Post-peak agreement of the biaxial test judged on ensembles (issue 21, item 3).

``biaxial_ensemble(seeds)`` runs, per packing realization (``material.seed``, same grading and
preparation), the pure DEM test with the shear *strain* held at zero (``loading.shear = "strain"``,
F_xy = F_yx = 0: the RVE response of the mirror-pair smooth quarter under its diagonal F) and the
smooth two-scale scene (``scenes/biaxial-two-scale-smooth.toml``: mirror pair, shared histories, every
Gauss point on that packing), with :func:`femdem_studies.reproduce.biaxial._run` (DEM in-process,
two-scale on local workers). Every curve, σ1 − σ3 [Pa] and ε_v [-] (contraction > 0) against ε1
[-], is interpolated onto one strain grid (0-12 %, 0.025 % spacing; ``quick``: 0-3 %), where the
run reached it (NaN beyond its last point). It records

* per seed: both runs' peaks (value, strain), the smooth run's largest |Δq| before its own DEM run's
  peak over that peak (``prepeak_dq_over_dem_peak``, from ``compare_curves``), reached strain, steps,
  Newton iterations (median / max), wall and CPU time;
* per ensemble (``pure DEM`` and ``two-scale smooth``): the per-seed grid curves, their mean, sample
  standard deviation (ddof 1), standard error sd/√n and count n at each grid strain;
* ``mean_curves``: at each grid strain |mean_smooth − mean_DEM| against the tolerance
  max(2 √(se_s² + se_d²), floor), their ratio, and the worst ratio with its strain. The floor is
  3 % of the mean DEM peak for σ1 − σ3 and 3 % of the range (max − min) of the mean DEM ε_v curve
  for ε_v (``FLOOR_REL``).
* with ``twins`` (default): the same pure DEM test once more per seed with the lateral stress
  σ0·(1 + 10⁻⁹) (``TWIN_PERTURBATION``, 10⁻⁴ Pa of 10⁵ Pa), the ``pure DEM twin`` ensemble. It
  calibrates both criteria on the DEM itself: per seed the twin's largest |Δq| before its DEM run's
  peak (``twin_prepeak_dq_over_dem_peak``: what a 10⁻⁹ perturbation does to one realization, the
  floor a before-peak bound can have), and ``twin_mean_curves``: the mean-curve criterion applied
  to the twin ensemble against the DEM ensemble, two ensembles of the same process on the same
  packings (as the smooth and DEM ensembles are).

It measures and records; the thresholds (ratio ≤ 1, before-peak within 1 %) are in the tests
(``tests/macro/biaxial_criteria.py``). Results ``biaxial-ensemble-<date>[-quick].json``, figures
``biaxial-ensemble-q.png`` and ``-volumetric.png`` (mean ± 1 s.d. shaded, every run thin).
"""

from __future__ import annotations

import datetime as _dt
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from femdem_macro.run_record import write_study_json
from femdem_protocol.scene import Scene, scene_hash

from .biaxial import CASES, QUICK, QUICK_DEM, SCENES, _load, _run, compare_curves, scene_variant

__all__ = ["biaxial_ensemble", "ensemble_stats", "mean_curve_criterion", "plot_ensemble", "QUICK_SEEDS"]

DEM = "pure DEM"
SMOOTH = "two-scale smooth"
TWIN = "pure DEM twin"
LABELS = (DEM, SMOOTH)
TWIN_PERTURBATION = 1.0e-9  # relative change of the twin's lateral stress σ0 [-]
GRID_STEP = 2.5e-4  # the grid's spacing in axial strain (0.025 %)
FULL_STRAIN = 0.12
QUICK_STRAIN = 0.03
QUICK_SEEDS = (1, 2, 3)
# the floor of the mean-curve tolerance, relative to the mean DEM peak (q) and to the range of the
# mean DEM ε_v curve (ε_v)
FLOOR_REL = 0.03
KEYS = {"q": "deviatoric_stress", "ev": "volumetric_strain"}
# The quick smooth runs: 100-disc RVEs (biaxial.QUICK) to 3 % in 0.2 % steps (15 steps, the scene's
# step size).
QUICK_SMOOTH_STEPS = 15


def _variants(seed: int, quick: bool, twins: bool = False) -> Iterator[tuple[str, Scene, str, Path]]:
    """The runs of one packing realization: ``(label, scene, folder, source scene path)``: the pure
    DEM test, with ``twins`` its σ0·(1 + 10⁻⁹) twin, and the smooth two-scale quarter."""
    dem_path, smooth_path = SCENES / CASES[DEM], SCENES / CASES[SMOOTH]
    over: dict[str, Any] = {"material.seed": seed}
    if quick:
        over.update(QUICK)
    dem_over = {**over, **(QUICK_DEM if quick else {}), "loading.shear": "strain"}
    dem = scene_variant(dem_path, dem_over, name=f"biaxial-dem-zero-shear-strain-seed-{seed}")
    yield DEM, dem, "dem-zero-shear-strain", dem_path
    if twins:
        sigma0 = float(dem.loading.lateral_stress) * (1.0 + TWIN_PERTURBATION)
        twin = scene_variant(
            dem_path,
            {**dem_over, "loading.lateral_stress": sigma0},
            name=f"biaxial-dem-zero-shear-strain-twin-seed-{seed}",
        )
        yield TWIN, twin, "dem-zero-shear-strain-twin", dem_path
    two_over = dict(over)
    if quick:
        two_over.update(
            {
                "macro.displacements.2.uy": -0.1 * QUICK_STRAIN,  # the quarter is 0.1 m high
                "solver.macro.initial_increment": 1.0 / QUICK_SMOOTH_STEPS,
                "solver.macro.max_increment": 1.0 / QUICK_SMOOTH_STEPS,
            }
        )
    smooth = scene_variant(smooth_path, two_over, name=f"biaxial-two-scale-smooth-seed-{seed}")
    yield SMOOTH, smooth, "two-scale-smooth", smooth_path


def _on_grid(curve: dict[str, list], grid: np.ndarray) -> dict[str, np.ndarray]:
    """``curve``'s q and ε_v at the grid strains (linear; NaN outside the run's strain range)."""
    e = np.asarray(curve["axial_strain"], dtype=float)
    order = np.argsort(e, kind="stable")
    e = e[order]
    out = {}
    for name, key in KEYS.items():
        y = np.asarray(curve[key], dtype=float)[order]
        v = np.interp(grid, e, y)
        v[(grid < e[0] - 1e-12) | (grid > e[-1] + 1e-12)] = np.nan
        out[name] = v
    return out


def ensemble_stats(rows: ArrayLike) -> dict[str, list]:
    """Mean, sample standard deviation (ddof 1), standard error sd/√n and count n per column of
    ``rows`` (one row per seed; NaN where a run did not reach that strain)."""
    rows = np.asarray(rows, dtype=float)
    n = np.sum(np.isfinite(rows), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.nansum(rows, axis=0)
        mean = np.where(n > 0, s / np.maximum(n, 1), np.nan)
        dev2 = np.nansum((rows - mean) ** 2, axis=0)
        sd = np.where(n > 1, np.sqrt(dev2 / np.maximum(n - 1, 1)), np.nan)
        se = sd / np.sqrt(np.maximum(n, 1))
    return {"mean": mean.tolist(), "sd": sd.tolist(), "se": se.tolist(), "n": n.astype(int).tolist()}


def mean_curve_criterion(grid, smooth: dict, dem: dict, floor: float) -> dict[str, Any]:
    """|mean_s − mean_d| against max(2 √(se_s² + se_d²), ``floor``) at every grid strain where both
    means exist (a single-run ensemble's se counts as 0): the worst ratio and its strain."""
    g = np.asarray(grid, dtype=float)
    ms, md = np.asarray(smooth["mean"], dtype=float), np.asarray(dem["mean"], dtype=float)
    ss, sd = (np.nan_to_num(np.asarray(x["se"], dtype=float)) for x in (smooth, dem))
    diff = np.abs(ms - md)
    tol = np.maximum(2.0 * np.sqrt(ss**2 + sd**2), floor)
    ok = np.isfinite(diff)
    ratio = np.where(ok, diff / tol, np.nan)
    if not ok.any():
        return {"floor": floor, "worst_ratio": float("nan"), "worst_strain": None, "points": 0}
    k = int(np.nanargmax(ratio))
    return {
        "floor": float(floor),
        "worst_ratio": float(ratio[k]),
        "worst_strain": float(g[k]),
        "worst_diff": float(diff[k]),
        "worst_tolerance": float(tol[k]),
        "points": int(ok.sum()),
        "strain_range": [float(g[ok].min()), float(g[ok].max())],
        "diff": diff.tolist(),
        "tolerance": tol.tolist(),
        "ratio": ratio.tolist(),
    }


def _run_summary(rec: dict[str, Any], scene: Scene) -> dict[str, Any]:
    """The cost and path of one run: reached strain, steps, Newton iterations, wall and CPU time."""
    its = rec.get("newton_iterations") or []
    return {
        "out": rec["out"],
        "scene": scene.name,
        "scene_hash": scene_hash(scene),
        "completed": rec["completed"],
        "stop": rec["stop"],
        "reused": rec["reused"],
        "reached_strain": rec["features"]["final_axial_strain"],
        "peak_q": rec["features"]["peak_q"],
        "strain_at_peak": rec["features"]["strain_at_peak"],
        "macro_steps": rec["macro_steps"],
        "total_cuts": rec.get("total_cuts", 0),
        "newton_iterations_median": float(np.median(its)) if its else None,
        "newton_iterations_max": int(max(its)) if its else None,
        "wall_time_s": rec["wall_time_s"],
        "cpu_s": rec["core_seconds"],
        "load_before": rec["load_before"],
        "load_after": rec["load_after"],
    }


def _prepeak(dem: dict[str, list], smooth: dict[str, list], until: float) -> tuple[float, float | None]:
    """Largest |q_smooth − q_DEM| over the DEM peak at the smooth run's points of strain ≤ ``until``
    (the DEM curve interpolated), and the strain where it is."""
    e_d, q_d = (np.asarray(dem[k], dtype=float) for k in ("axial_strain", "deviatoric_stress"))
    e_s, q_s = (np.asarray(smooth[k], dtype=float) for k in ("axial_strain", "deviatoric_stress"))
    o = np.argsort(e_d, kind="stable")
    e_d, q_d = e_d[o], q_d[o]
    m = (e_s >= e_d[0]) & (e_s <= until) & (e_s > 0)
    if not m.any():
        return float("nan"), None
    dq = np.abs(q_s[m] - np.interp(e_s[m], e_d, q_d)) / float(q_d.max())
    k = int(np.argmax(dq))
    return float(dq[k]), float(e_s[m][k])


def _per_seed(seed: int, runs: dict[str, dict], curves: dict[str, dict]) -> dict[str, Any]:
    pre = compare_curves(curves[DEM], curves[SMOOTH])
    e_dem, e_smooth = runs[DEM]["strain_at_peak"], runs[SMOOTH]["strain_at_peak"]
    _, at = _prepeak(curves[DEM], curves[SMOOTH], e_dem)
    first, at_first = _prepeak(curves[DEM], curves[SMOOTH], min(e_dem, e_smooth))
    twin: dict[str, Any] = {}
    if TWIN in curves:
        t_pre, t_at = _prepeak(curves[DEM], curves[TWIN], e_dem)
        twin = {
            "twin_prepeak_dq_over_dem_peak": t_pre,
            "twin_prepeak_dq_strain": t_at,
            "twin_peak": {"value": runs[TWIN]["peak_q"], "strain": runs[TWIN]["strain_at_peak"]},
        }
    return {
        "seed": seed,
        "peak": {k: {"value": runs[k]["peak_q"], "strain": runs[k]["strain_at_peak"]} for k in LABELS},
        # before the DEM run's peak (the measure), and where it is
        "prepeak_dq_over_dem_peak": pre["max_dq_over_peak_prepeak"],
        "prepeak_dq_strain": at,
        # before the earlier of the two runs' peaks (a diagnostic: what a late DEM peak adds)
        "before_first_peak_dq_over_dem_peak": first,
        "before_first_peak_dq_strain": at_first,
        "whole_curve_dq_over_dem_peak": pre["max_dq_over_peak"],
        **twin,
        "runs": runs,
    }


def _ensembles(grid: np.ndarray, curves: dict[int, dict[str, dict]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    labels = LABELS + ((TWIN,) if all(TWIN in c for c in curves.values()) else ())
    for label in labels:
        on = [_on_grid(curves[s][label], grid) for s in curves]
        out[label] = {
            name: {"per_seed": [o[name].tolist() for o in on], **ensemble_stats([o[name] for o in on])} for name in KEYS
        }
    return out


def _peak_stats(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    out = {}
    for label in LABELS:
        v = np.array([p["peak"][label]["value"] for p in per_seed], dtype=float)
        e = np.array([p["peak"][label]["strain"] for p in per_seed], dtype=float)
        ddof = 1 if v.size > 1 else 0
        out[label] = {
            "value_mean": float(v.mean()),
            "value_sd": float(v.std(ddof=ddof)),
            "strain_mean": float(e.mean()),
            "strain_sd": float(e.std(ddof=ddof)),
        }
    return out


def _criteria(grid: np.ndarray, ens: dict[str, Any], peaks: dict[str, Any], other: str = SMOOTH) -> dict[str, Any]:
    """The mean-curve criterion of the ``other`` ensemble (the smooth two-scale one, or the DEM
    twins) against the pure DEM ensemble."""
    q_floor = FLOOR_REL * peaks[DEM]["value_mean"]
    ev_mean = np.asarray(ens[DEM]["ev"]["mean"], dtype=float)
    ev_floor = FLOOR_REL * float(np.nanmax(ev_mean) - np.nanmin(ev_mean))
    return {
        "floor_rel": FLOOR_REL,
        "q": {
            **mean_curve_criterion(grid, ens[other]["q"], ens[DEM]["q"], q_floor),
            "floor_of": "0.03 x mean DEM peak (mean of the per-seed peaks)",
        },
        "ev": {
            **mean_curve_criterion(grid, ens[other]["ev"], ens[DEM]["ev"], ev_floor),
            "floor_of": "0.03 x (max - min) of the mean DEM ev curve",
        },
    }


def biaxial_ensemble(
    seeds: Iterable[int] = range(1, 9),
    quick: bool = False,
    out: Path | None = None,
    workers: int = 2,
    figures_dir: Path | None = None,
    results_dir: Path | None = None,
    reuse: bool = False,
    twins: bool = True,
) -> dict[str, Any]:
    """Run the pure DEM (F_xy = 0) and smooth two-scale test on each packing seed, compare the
    ensembles on the common strain grid; returns the study (also written as JSON, with figures).

    ``out``: the runs' folder (``<out>/seed-<s>/{dem-zero-shear-strain,two-scale-smooth}``, default
    ``out/reproduce-biaxial-ensemble-{full,quick}``); ``results_dir`` / ``figures_dir`` default to
    ``out`` / ``out/figures``; ``reuse``: take a completed earlier run of the same scene;
    ``twins``: also run each seed's σ0·(1 + 10⁻⁹) DEM twin (module docstring).
    """
    seeds = tuple(int(s) for s in seeds)
    tag = "quick" if quick else "full"
    out = Path(out or Path("out") / f"reproduce-biaxial-ensemble-{tag}")
    out.mkdir(parents=True, exist_ok=True)
    t_study = time.perf_counter()
    curves: dict[int, dict[str, dict]] = {}
    per_seed = []
    for s in seeds:
        runs, curves[s] = {}, {}
        for label, scene, folder, path in _variants(s, quick, twins):
            rec, curves[s][label] = _run(f"{label}, seed {s}", scene, out / f"seed-{s}" / folder, workers, path, reuse)
            runs[label] = _run_summary(rec, scene)
        per_seed.append(_per_seed(s, runs, curves[s]))
    strain = QUICK_STRAIN if quick else FULL_STRAIN
    grid = np.linspace(0.0, strain, int(round(strain / GRID_STEP)) + 1)
    ens = _ensembles(grid, curves)
    peaks = _peak_stats(per_seed)
    date = _dt.date.today().isoformat()
    study: dict[str, Any] = {
        "date": date,
        "quick": quick,
        "command": "femdem reproduce biaxial-ensemble"
        + (" --quick" if quick else "")
        + f" --seeds {','.join(map(str, seeds))}",
        "seeds": list(seeds),
        "workers": workers,
        "wall_time_s": time.perf_counter() - t_study,
        "cpu_s": float(sum(r["cpu_s"] or 0.0 for p in per_seed for r in p["runs"].values())),
        "load_at_end": _load(),
        "grid": {"axial_strain": grid.tolist(), "step": GRID_STEP},
        "per_seed": per_seed,
        "peaks": peaks,
        "prepeak_dq_over_dem_peak_max": float(max(p["prepeak_dq_over_dem_peak"] for p in per_seed)),
        "ensembles": ens,
        "mean_curves": _criteria(grid, ens, peaks),
        **(
            {
                "twin_perturbation": {"loading.lateral_stress": f"x (1 + {TWIN_PERTURBATION:g})"},
                "twin_prepeak_dq_over_dem_peak_max": float(max(p["twin_prepeak_dq_over_dem_peak"] for p in per_seed)),
                "twin_mean_curves": _criteria(grid, ens, peaks, other=TWIN),
            }
            if TWIN in ens
            else {}
        ),
        "curves": {str(s): curves[s] for s in seeds},
    }
    results_dir = Path(results_dir or out)
    results_dir.mkdir(parents=True, exist_ok=True)
    path = results_dir / f"biaxial-ensemble-{date}{'-quick' if quick else ''}.json"
    figs = plot_ensemble(study, Path(figures_dir or out / "figures"))
    study.update(results=str(path), figures=[str(p) for p in figs])
    write_study_json(path, study)
    return study


def plot_ensemble(study: dict[str, Any], fig_dir: Path, stem: str = "biaxial-ensemble") -> list[Path]:
    """``<stem>-q.png`` (σ1 − σ3) and ``<stem>-volumetric.png`` (ε_v) against ε1: each ensemble's
    mean ± 1 s.d. shaded, its mean bold, every run thin."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    colour = {DEM: "k", SMOOTH: "tab:blue"}
    names = {DEM: "pure DEM, F_xy = 0", SMOOTH: "two-scale smooth"}
    g = 100.0 * np.asarray(study["grid"]["axial_strain"], dtype=float)
    n = len(study["seeds"])
    paths = []
    for name, ylabel, scale, suffix, title in (
        ("q", "deviatoric stress σ₁ − σ₃ [kPa]", 1e-3, "q", "(a) stress–strain"),
        ("ev", "volumetric strain ε_v [%] (contraction > 0)", 100.0, "volumetric", "(b) volume change"),
    ):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for label in LABELS:
            e = study["ensembles"][label][name]
            m, sd = (scale * np.asarray(e[k], dtype=float) for k in ("mean", "sd"))
            for row in e["per_seed"]:
                ax.plot(g, scale * np.asarray(row, dtype=float), color=colour[label], lw=0.4, alpha=0.45)
            ax.fill_between(g, m - sd, m + sd, color=colour[label], alpha=0.18, lw=0)
            ax.plot(g, m, color=colour[label], lw=1.8, label=f"{names[label]}: mean ± 1 s.d. of {n}")
        if TWIN in study["ensembles"]:
            m = scale * np.asarray(study["ensembles"][TWIN][name]["mean"], dtype=float)
            ax.plot(g, m, color="tab:orange", lw=1.0, ls="--", label=f"pure DEM, σ0·(1 + 1e-9): mean of {n}")
        crit = study["mean_curves"][name]
        ax.set_xlabel("axial strain ε₁ [%]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}; worst |Δmean| / tol = {crit['worst_ratio']:.2f}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        p = fig_dir / f"{stem}-{suffix}.png"
        fig.savefig(p, dpi=150, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths
