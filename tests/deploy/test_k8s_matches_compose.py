"""deploy/k8s and docker-compose.yml describe the same services: images, commands, environment,
probes and grace periods agree (read from both files; the cluster's host names differ)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
HOSTS = {"redis://redis:": "redis://femdem-redis:", "tcp://api:": "tcp://femdem-api:"}


def _compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]


def _k8s() -> dict:
    """{component: (workload spec, container)} of deploy/k8s/*.yaml."""
    out = {}
    for f in sorted((ROOT / "deploy" / "k8s").glob("*.yaml")):
        for doc in yaml.safe_load_all(f.read_text()):
            if doc and doc["kind"] in ("Deployment", "StatefulSet"):
                pod = doc["spec"]["template"]["spec"]
                out[doc["metadata"]["labels"]["component"]] = (pod, pod["containers"][0])
    return out


def _seconds(value: str) -> int:
    m = re.fullmatch(r"(\d+)s", value)
    assert m, value
    return int(m.group(1))


def _on_cluster(args: list[str]) -> list[str]:
    out = []
    for a in args:
        for a_compose, a_k8s in HOSTS.items():
            a = a.replace(a_compose, a_k8s)
        out.append(a)
    return out


@pytest.mark.parametrize("service", ["redis", "api", "rve-worker"])
def test_same_image_command_and_environment(service) -> None:
    compose, (pod, k8s) = _compose()[service], _k8s()[service]
    assert k8s["image"] == compose["image"]
    cmd = _on_cluster(compose["command"])
    if service == "redis":   # the image's entry point takes redis-server's flags alone
        assert cmd[0] == "redis-server" and k8s["args"] == cmd[1:]
    else:
        assert k8s["args"] == cmd
    assert {e["name"] for e in k8s.get("env", [])} == set(compose.get("environment", {}))
    for e in k8s.get("env", []):
        if "value" in e:
            assert e["value"] == str(compose["environment"][e["name"]]), e["name"]


def test_probes_match_the_healthchecks() -> None:
    compose, k8s = _compose(), _k8s()
    # API: compose's healthcheck fetches /readyz; the k8s readiness probe asks the same path and port
    api_probe = k8s["api"][1]["readinessProbe"]
    assert "http://127.0.0.1:8000/readyz" in " ".join(compose["api"]["healthcheck"]["test"])
    assert api_probe["httpGet"] == {"path": "/readyz", "port": 8000}
    assert api_probe["periodSeconds"] == _seconds(compose["api"]["healthcheck"]["interval"])
    # worker: the same health-file command, the same period
    worker_probe = k8s["rve-worker"][1]["livenessProbe"]
    assert ["CMD", *worker_probe["exec"]["command"]] == compose["rve-worker"]["healthcheck"]["test"]
    assert worker_probe["periodSeconds"] == _seconds(compose["rve-worker"]["healthcheck"]["interval"])
    assert worker_probe.get("failureThreshold", 3) == compose["rve-worker"]["healthcheck"]["retries"]
    # redis: ping
    redis_probe = k8s["redis"][1]["readinessProbe"]
    assert ["CMD", *redis_probe["exec"]["command"]] == compose["redis"]["healthcheck"]["test"]
    assert redis_probe["periodSeconds"] == _seconds(compose["redis"]["healthcheck"]["interval"])


def test_worker_grace_period_matches() -> None:
    pod, _ = _k8s()["rve-worker"]
    assert pod["terminationGracePeriodSeconds"] == _seconds(_compose()["rve-worker"]["stop_grace_period"])
