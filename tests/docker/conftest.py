"""Tests on real containers: the compose stack built from deploy/ (``make test-docker``).

Collected only when the marker expression names ``docker`` (``pytest -m docker tests/docker``), so
the default ``make test`` (``-m "not slow"``) never touches Docker. Without a Docker engine they
fail under CI (``CI`` set) and are skipped elsewhere.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from compose_stack import DEMO, ROOT, Stack  # noqa: E402


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "docker: needs a Docker engine; builds and runs the compose stack "
                                       "(make test-docker)")


def pytest_ignore_collect(collection_path, config):
    if collection_path.is_relative_to(HERE) and "docker" not in (config.getoption("markexpr") or ""):
        return True
    return None


@pytest.fixture(scope="session")
def docker_engine():
    import docker

    try:
        client = docker.from_env(timeout=30)
        client.ping()
    except Exception as exc:  # noqa: BLE001 - any reason the engine does not answer
        message = f"no Docker engine answers: {type(exc).__name__}: {exc}"
        if os.environ.get("CI"):
            pytest.fail(message + " (CI is set: the docker tests must run)")
        pytest.skip(message)
    return client


@pytest.fixture(scope="session")
def images(docker_engine):
    """The stack's images, built from deploy/ (cached layers after the first build)."""
    missing = [t for t in ("python:3.11-slim", "redis:7.2")
               if not docker_engine.images.list(name=t)]
    assert not missing, f"base images {missing} missing: run deploy/offline-base.sh (or pull them)"
    Stack(name="femdembuild").compose("build", "--force-rm", timeout_s=1500)
    return ["femdem/api:0.1.0", "femdem/rve-worker:0.1.0"]


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> dict:
    """scenes/demo-two-scale.toml run embedded (``femdem run``): its results.json."""
    out = tmp_path_factory.mktemp("embedded") / "run"
    p = subprocess.run([sys.executable, "-m", "femdem_protocol", "run", str(DEMO), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    assert doc["summary"]["completed"], doc["summary"]
    return doc
