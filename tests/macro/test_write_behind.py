"""The run's write-behind: durability tasks in order, a failure stops the queue, bounded lag; a step
event of a two-scale run names a step whose progress.json and checkpoint are already written."""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from femdem_macro.fe import Checkpoint
from femdem_macro.runner import execute
from femdem_macro.write_behind import WriteBehind
from femdem_protocol.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "elastic-plate-neo-hookean.toml"


def test_tasks_run_in_submission_order():
    done: list[int] = []
    wb = WriteBehind(max_pending=3)
    try:
        for i in range(40):
            wb.submit(lambda i=i: (time.sleep(0.001 * (i % 3)), done.append(i)))
        wb.flush()
        assert done == list(range(40))
        assert wb.tasks == 40 and wb.busy_s > 0
    finally:
        wb.close()


def test_failed_task_skips_the_rest_and_is_raised():
    done: list[str] = []

    def fail():
        raise OSError("disk full")

    wb = WriteBehind(max_pending=4)
    wb.submit(done.append, "commit 1")
    wb.submit(fail)
    wb.submit(done.append, "checkpoint 2")  # must not run after the failed commit
    with pytest.raises(OSError, match="disk full"):
        wb.flush()
    with pytest.raises(OSError, match="disk full"):
        wb.submit(done.append, "commit 3")
    wb.close()  # does not raise again
    assert done == ["commit 1"]


def test_submit_waits_while_max_pending_tasks_are_unfinished():
    gate = threading.Event()
    wb = WriteBehind(max_pending=1)
    wb.submit(gate.wait)
    returned = threading.Event()
    t = threading.Thread(target=lambda: (wb.submit(lambda: None), returned.set()), daemon=True)
    t.start()
    assert not returned.wait(0.2)  # the first task still runs: the second submit waits
    gate.set()
    assert returned.wait(5.0)
    wb.flush()
    wb.close()
    assert wb.tasks == 2 and wb.wait_s > 0.0


def test_bad_max_pending_is_refused():
    with pytest.raises(ValueError, match="max_pending"):
        WriteBehind(max_pending=0)


def test_step_event_comes_after_its_records_are_written(tmp_path):
    out = tmp_path / "run"
    seen: list[tuple[int, int, int]] = []

    def on_event(ev):
        if ev["type"] == "step":
            prog = json.loads((out / "progress.json").read_text())
            seen.append((ev["step"], prog["steps"][-1]["step"], Checkpoint.load(out / "checkpoint.npz").step))

    summary = execute(load_scene(SCENE), out, on_event=on_event, workers=0)
    results = json.loads((out / "results.json").read_text())
    n = len(results["steps"])
    assert n >= 3 and [s for s, _, _ in seen] == list(range(1, n + 1))
    assert all(p == s and c == s for s, p, c in seen), seen
    prog = json.loads((out / "progress.json").read_text())  # the last one: everything the run recorded
    assert prog["steps"] == results["steps"] and prog["curve"] == results["curve"]
    wb = summary["write_behind"]
    assert wb["tasks"] == n and wb["busy_s"] > 0.0


def test_rve_run_cancelled_at_a_step_event_resumes_bit_exact(tmp_path):
    """RVE material (in-process backend, commits through the write-behind): a cancel set by step 1's
    event stops the run with step 1 committed in the store and checkpointed, nothing of step 2
    committed; the resumed run ends as the uninterrupted one, bit for bit."""
    from femdem_studies.reproduce.biaxial import scene_variant
    from femdem_macro.rve_setup import run_id_of
    from femdem_protocol.runs import RunCancelled
    from femdem_protocol.store import open_store

    scene = scene_variant(ROOT / "scenes" / "demo-two-scale.toml",
                          {"material.n_grains": 40, "macro.displacements.2.uy": -0.0006,
                           "solver.macro.initial_increment": 1 / 3, "solver.macro.max_increment": 1 / 3,
                           "output.figures": False, "output.vtk": False})
    full, part = tmp_path / "full", tmp_path / "part"
    assert execute(scene, full, workers=0)["steps"] == 3
    cancel = threading.Event()

    def stop_at_1(ev):
        if ev["type"] == "step" and ev["step"] == 1:
            cancel.set()

    with pytest.raises(RunCancelled, match="after step 1"):
        execute(scene, part, on_event=stop_at_1, cancel=cancel, workers=0)
    store = open_store(f"local:{part / 'store'}")
    try:
        assert store.get_committed(run_id_of(part)).step == 1
    finally:
        store.close()
    assert Checkpoint.load(part / "checkpoint.npz").step == 1
    assert execute(scene, part, workers=0, resume=True)["resumed_from_step"] == 1
    a, b = (json.loads((p / "results.json").read_text()) for p in (full, part))
    assert a["curve"] == b["curve"]
    assert [s["gauss"] for s in a["steps"]] == [s["gauss"] for s in b["steps"]]
