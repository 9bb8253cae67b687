"""Every run reports its own cost: the step events' breakdown (DEM, transport, store, FE, idle)
is each step's own time, and the summary's ``cost`` is their sum, never more than the wall time."""

from __future__ import annotations

import json
from pathlib import Path

from femdem_studies.bench.accuracy import scene_with
from femdem_macro.runner import COST_KEYS, execute

ROOT = Path(__file__).resolve().parents[2]


def _run(scene, out: Path):
    events = []
    summary = execute(scene, out, on_event=events.append, workers=0)
    steps = [e for e in events if e["type"] == "step"]
    return summary, steps


def test_pure_dem_run_cost_is_the_sum_of_its_segments(tmp_path: Path) -> None:
    # 1.1 % axial strain: three 0.5 % segments, so a cumulative (instead of per-segment) time would show
    scene = scene_with(ROOT / "scenes/biaxial-dem.toml",
                       {"material.n_grains": 100, "material.d_min": 2e-3, "material.d_max": 8e-3,
                        "loading.axial_strain": 0.011, "loading.strain_per_step": 4e-7,
                        "output.vtk": False, "output.figures": False})
    summary, steps = _run(scene, tmp_path / "dem")
    assert len(steps) == 3
    total = sum(s["cost"]["dem_s"] for s in steps)
    assert set(summary["cost"]) == set(COST_KEYS)
    assert abs(summary["cost"]["dem_s"] - total) <= 1e-9 * max(1.0, total)
    assert 0.0 < summary["cost"]["dem_s"] <= summary["wall_time_s"]
    # each segment's time is its own: the segments' times increase no faster than the wall clock
    assert steps[-1]["cost"]["dem_s"] < steps[-1]["wall_time_s"]


def test_two_scale_run_cost_adds_up_to_at_most_its_wall_time(tmp_path: Path) -> None:
    scene = scene_with(ROOT / "scenes/elastic-plate-neo-hookean.toml",
                       {"output.vtk": False, "output.figures": False})
    summary, steps = _run(scene, tmp_path / "fe")
    assert steps and summary["completed"]
    for k in COST_KEYS:
        assert summary["cost"][k] == sum(s["cost"][k] for s in steps) >= 0.0
    assert summary["cost"]["fe_s"] > 0.0 and summary["cost"]["dem_s"] == 0.0  # no RVE in this scene
    assert sum(summary["cost"].values()) <= summary["wall_time_s"]


def test_transport_is_the_backend_time_no_worker_computed() -> None:
    """Closed forms of ``transport_seconds``: wall − max(Σ c_j / workers, max c_j), at least 0."""
    from femdem_macro.materials.rve import transport_seconds

    job = [{"time_s": 0.25, "store_s": 0.05}]  # c_j = 0.3 s
    assert abs(transport_seconds(1.0, [job, job], 2) - 0.7) < 1e-12  # each worker one job
    assert abs(transport_seconds(1.0, [job] * 4, 2) - 0.4) < 1e-12  # two jobs a worker
    assert abs(transport_seconds(1.0, [job, [{"time_s": 0.9}]], 4) - 0.1) < 1e-12  # the longest job bounds it
    assert transport_seconds(0.2, [job] * 4, 2) == 0.0  # never negative
    assert transport_seconds(0.5, [], 2) == 0.0


def test_two_scale_run_on_workers_measures_transport(tmp_path: Path) -> None:
    """With 2 worker processes every step has transport > 0 (the round trips through the broker),
    and DEM + store + transport (each as wall time of the driver) stay within the step's wall time."""
    scene = scene_with(ROOT / "scenes" / "demo-two-scale.toml",
                       {"material.n_grains": 40, "macro.displacements.2.uy": -0.0006,
                        "solver.macro.initial_increment": 1 / 3, "solver.macro.max_increment": 1 / 3,
                        "output.figures": False, "output.vtk": False})
    summary = execute(scene, tmp_path / "run", workers=2)
    steps = json.loads((tmp_path / "run" / "results.json").read_text())["steps"]  # wall_time_s: the step's
    assert summary["completed"] and len(steps) == 3
    for s in steps:
        c = s["cost"]
        assert c["transport_s"] > 0.0, c
        assert c["dem_s"] + c["store_s"] + c["transport_s"] <= s["wall_time_s"], (c, s["wall_time_s"])
    assert summary["cost"]["transport_s"] == sum(s["cost"]["transport_s"] for s in steps)
