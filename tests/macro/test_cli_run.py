"""``femdem run`` and the top-level command through the installed entry point (issue 24 point 4):
``--version``, ``--resume DIR`` after Ctrl-C or SIGKILL (the same curve as an uninterrupted run),
a non-empty ``--out`` refused unless ``--force``, no traceback for user errors, the summary line of
a pure-DEM run, the progress bar's ETA.

Scenes: ``scenes/demo-two-scale.toml`` reduced to 40-grain RVEs and 10 load steps of 0.06 mm
(about 0.3 s a step in process), ``scenes/biaxial-dem.toml`` reduced to 40 grains and 0.2 %
strain, ``scenes/elastic-plate-neo-hookean.toml`` as it is.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from femdem_protocol import __version__

ROOT = Path(__file__).resolve().parents[2]
FEMDEM = Path(sys.executable).with_name("femdem")
STEPS = 10


def _reduced(src: str, pairs: dict[str, str]) -> str:
    text = (ROOT / "scenes" / src).read_text(encoding="utf-8")
    for old, new in pairs.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


TWO_SCALE = _reduced("demo-two-scale.toml", {
    'name = "demo-two-scale"': 'name = "cli-resume"',
    "n_grains = 100": "n_grains = 40",
    "uy = -0.006": "uy = -0.0006",
    "initial_increment = 0.05": f"initial_increment = {1 / STEPS}",
    "max_increment = 0.1": f"max_increment = {1 / STEPS}",
}) + "\n[output]\nfigures = false\nvtk = false\n"
DEM = _reduced("biaxial-dem.toml", {
    "n_grains = 400": "n_grains = 40",
    "axial_strain = 0.12": "axial_strain = 0.002",
    "strain_per_step = 5.0e-8": "strain_per_step = 1.0e-6",
    "record_every = 2.5e-4": "record_every = 5.0e-4",
}) + "\n[output]\nfigures = false\nvtk = false\n"


def femdem(cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    if not FEMDEM.exists():
        pytest.fail(f"{FEMDEM} is not installed (pip install -e ./protocol)")
    return subprocess.run([str(FEMDEM), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def no_traceback(done: subprocess.CompletedProcess) -> str:
    text = done.stdout + done.stderr
    assert "Traceback" not in text and "│" not in text, text  # no (rich) traceback
    return text


def curve_and_gauss(out: Path) -> tuple:
    doc = json.loads((out / "results.json").read_text())
    return doc["curve"], [s["gauss"] for s in doc["steps"]], doc["summary"]


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("cli-run")
    (folder / "scene.toml").write_text(TWO_SCALE)
    return folder


@pytest.fixture(scope="module")
def reference(work: Path) -> tuple:
    """The uninterrupted run's curve, Gauss-point fields and summary."""
    done = femdem(work, "run", "scene.toml", "--out", "reference", "--workers", "0")
    assert done.returncode == 0, done.stderr
    assert f"completed: {STEPS} steps" in done.stderr
    return curve_and_gauss(work / "reference")


def test_version_prints_the_package_version(tmp_path: Path) -> None:
    done = femdem(tmp_path, "--version")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"femdem {__version__} (")
    assert __version__ == (ROOT / "VERSION").read_text().strip()
    assert "femdem-macro " in done.stdout and "femdem-protocol " in done.stdout


@pytest.mark.parametrize("sig", ["SIGINT", "SIGKILL"])
def test_resume_after_an_interruption_gives_the_uninterrupted_curve(work: Path, reference: tuple, sig: str) -> None:
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) or SIGKILL after the third
    committed step; ``femdem run --resume DIR`` continues from the checkpoint to the same curve and
    Gauss-point fields, bit for bit."""
    out = work / f"killed-{sig}"
    p = subprocess.Popen([str(FEMDEM), "run", "scene.toml", "--out", out.name, "--workers", "0"], cwd=work,
                         stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    deadline = time.monotonic() + 240
    steps = 0
    while steps < 3 and p.poll() is None and time.monotonic() < deadline:
        try:
            steps = len(json.loads((out / "progress.json").read_text())["steps"])
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.01)
    assert p.poll() is None, "the run ended before it could be interrupted"
    os.killpg(p.pid, getattr(signal, sig))
    _, stderr = p.communicate(timeout=120)
    assert 3 <= steps < STEPS
    manifest = json.loads((out / "manifest.json").read_text())
    if sig == "SIGINT":
        assert p.returncode == 130, stderr
        assert f"femdem run --resume {out.name}" in stderr and "Traceback" not in stderr, stderr
        assert manifest["status"] == "interrupted"
    else:
        assert p.returncode == -signal.SIGKILL
        assert manifest["status"] == "running"  # nobody could say otherwise

    done = femdem(work, "run", "--resume", out.name, "--workers", "0")
    assert done.returncode == 0, done.stderr
    curve, gauss, summary = curve_and_gauss(out)
    assert summary["resumed_from_step"] >= 3 and summary["steps"] == STEPS
    assert f"(resumed after step {summary['resumed_from_step']})" in done.stderr
    assert curve == reference[0] and gauss == reference[1]

    again = femdem(work, "run", "--resume", out.name, "--workers", "0")  # a completed run: nothing to resume
    assert again.returncode == 2 and "completed: nothing to resume" in no_traceback(again)


def test_resume_refusals(work: Path, reference: tuple, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    done = femdem(work, "run", "--resume", str(tmp_path / "empty"))
    assert done.returncode == 2 and "--resume" in no_traceback(done) and "no manifest.json" in done.stderr
    manifest = json.loads((work / "reference" / "manifest.json").read_text())
    (tmp_path / "failed").mkdir()
    (tmp_path / "failed" / "manifest.json").write_text(json.dumps({**manifest, "status": "failed"}))
    (tmp_path / "other.toml").write_text(TWO_SCALE.replace("n_grains = 40", "n_grains = 41"))
    done = femdem(work, "run", str(tmp_path / "other.toml"), "--resume", str(tmp_path / "failed"))
    assert done.returncode == 2 and "not the scene of the run" in no_traceback(done)
    done = femdem(work, "run", "--resume", "reference", "--out", str(tmp_path / "x"))
    assert done.returncode == 2 and "--out" in no_traceback(done)
    done = femdem(work, "run")
    assert done.returncode == 2 and "SCENE" in no_traceback(done)
    assert not (tmp_path / "x").exists()


def _listing(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_out_not_empty_is_refused_and_force_replaces_the_run_files(tmp_path: Path) -> None:
    plate = (ROOT / "scenes" / "elastic-plate-neo-hookean.toml").read_text(encoding="utf-8")
    (tmp_path / "plate.toml").write_text(plate + "\n[output]\nfigures = false\nvtk = false\n")
    out = tmp_path / "o"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "stale.png").write_bytes(b"old figure")
    (out / "checkpoint.npz").write_bytes(b"an earlier run's checkpoint")
    (out / "notes.txt").write_text("mine")
    before = _listing(out)

    done = femdem(tmp_path, "run", "plate.toml", "--out", "o", "--workers", "0")
    text = no_traceback(done)
    assert done.returncode == 2 and "--out" in text and "not empty" in text and "--force" in text, text
    assert _listing(out) == before  # untouched

    done = femdem(tmp_path, "run", "plate.toml", "--out", "o", "--workers", "0", "--force")
    assert done.returncode == 0, done.stderr
    after = _listing(out)
    assert after["notes.txt"] == b"mine"  # not a run file: kept
    assert "figures/stale.png" not in after  # the earlier run's figures are gone
    assert after["checkpoint.npz"] != before["checkpoint.npz"]  # the new run's checkpoint
    assert json.loads(after["manifest.json"])["status"] == "completed"
    assert json.loads(after["results.json"])["summary"]["completed"] is True


def test_schema_into_a_missing_folder_names_the_path(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "x.json"
    done = femdem(tmp_path, "schema", "--out", str(target))
    text = no_traceback(done)
    assert done.returncode == 2 and "--out" in text and str(target) in text, text
    assert not (tmp_path / "missing").exists()


def test_a_dem_run_reports_its_dem_steps_and_core_seconds(tmp_path: Path) -> None:
    (tmp_path / "dem.toml").write_text(DEM)
    done = femdem(tmp_path, "run", "dem.toml", "--out", "d", "--workers", "0")
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    line = next(x for x in done.stderr.splitlines() if x.startswith("completed:"))
    assert f"completed: {summary['dem_steps']} DEM steps" in line and "- steps" not in line
    core = float(line.split("core-seconds ")[1].split()[0])
    assert core > 0.1  # the DEM ran in this process: its CPU time is counted


def test_progress_bar_shows_an_eta() -> None:
    """The bar's ETA after two steps at a known rate: load factor 0.1 per 2 s of a fake clock,
    0.8 left at step 2 -> 16 s (0:00:16)."""
    from rich.console import Console

    from femdem_macro.run import _progress_bar

    now = [0.0]
    buf = io.StringIO()
    con = Console(file=buf, force_terminal=True, width=200, color_system=None)
    progress, on_event = _progress_bar(con, "demo", get_time=lambda: now[0])
    ev = {"type": "step", "axial_strain": 0.001, "deviatoric_stress": 1e3, "newton_iterations": 2}
    with progress:
        for k in (1, 2):
            now[0] += 2.0
            on_event({**ev, "step": k, "load_factor": 0.1 * k})
        progress.refresh()
    text = buf.getvalue()
    assert "ETA" in text and "0:00:16" in text, text
