"""docker-compose.yml and deploy/ checked offline (no Docker engine runs on these machines)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]


def _need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        if os.environ.get("CI"):
            pytest.fail(f"{tool} is missing; .ci/run installs it")
        pytest.skip(f"{tool} not installed (apt-get install {tool})")
    return path


def test_compose_file_is_valid() -> None:
    exe = _need("docker-compose")
    r = subprocess.run([exe, "-f", str(ROOT / "docker-compose.yml"), "config", "-q"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_compose_services_and_scaling() -> None:
    doc = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = doc["services"]
    assert {"redis", "api", "rve-worker"} <= set(services)
    worker = services["rve-worker"]
    # a scalable service has no fixed container name and publishes no host port
    assert "container_name" not in worker and "ports" not in worker
    redis_cmd = " ".join(services["redis"]["command"])
    assert "--appendonly yes" in redis_cmd and "--maxmemory-policy noeviction" in redis_cmd
    assert any(v.startswith("redis-data:") for v in services["redis"]["volumes"])
    for name in ("redis", "api", "rve-worker"):
        assert "healthcheck" in services[name], name
    # loopback only; FEMDEM_API_PORT moves it (the docker tests use a free port)
    assert services["api"]["ports"] == ["127.0.0.1:${FEMDEM_API_PORT:-8000}:8000"]


def test_kubernetes_manifests_validate() -> None:
    kv = pytest.importorskip("kubernetes_validate")
    files = sorted((ROOT / "deploy" / "k8s").glob("*.yaml"))
    kinds = set()
    for f in files:
        for doc in yaml.safe_load_all(f.read_text()):
            kinds.add(doc["kind"])
            kv.validate(doc, "1.30", strict=True)
    assert {"Deployment", "StatefulSet", "Service"} <= kinds


@pytest.mark.parametrize("dockerfile", sorted((ROOT / "deploy").glob("Dockerfile.*")), ids=lambda p: p.name)
def test_dockerfile_copies_existing_paths(dockerfile: Path) -> None:
    text = dockerfile.read_text()
    copies = re.findall(r"^COPY\s+(?!--from=)(\S+)\s+\S+", text, flags=re.M)  # not a stage's files
    assert copies
    for src in copies:
        assert (ROOT / src).exists(), f"{dockerfile.name}: COPY {src} does not exist"


def test_worker_image_carries_only_worker_and_protocol() -> None:
    text = (ROOT / "deploy" / "Dockerfile.worker").read_text()
    assert "macro" not in text
    import tomllib

    deps = tomllib.loads((ROOT / "rve-worker" / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {re.split(r"[<>=!~ ]", d)[0] for d in deps}
    assert "femdem-macro" not in names and {"femdem-protocol", "numba"} <= names


def test_dependencies_are_pinned_ranges() -> None:
    import tomllib

    for pkg in ("protocol", "rve-worker", "macro"):
        deps = tomllib.loads((ROOT / pkg / "pyproject.toml").read_text())["project"]["dependencies"]
        for d in deps:
            assert ">=" in d and "<" in d, f"{pkg}: {d} is not a pinned range"
