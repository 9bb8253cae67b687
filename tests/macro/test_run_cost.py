"""Every run reports its own cost: the step events' breakdown (DEM, transport, store, FE, idle)
is each step's own time, and the summary's ``cost`` is their sum, never more than the wall time."""

from __future__ import annotations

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
