"""A real docker-compose stack of femdem (docker-compose.yml) under its own project name.

:class:`Stack` drives the compose CLI (``docker compose`` when the v2 plugin is there, else
``docker-compose`` v1) as a user does, and the Docker SDK (``docker``) for what a user would do
with ``docker kill / pause / network disconnect / restart``; :class:`Api` talks REST and SSE to
the published API port. Everything is named after the project, so ``down -v`` and
:meth:`Stack.leftovers` find exactly what the stack created.
"""
from __future__ import annotations

import io
import json
import os
import re
import socket
import subprocess
import tarfile
import time
import uuid
from pathlib import Path

import docker
import httpx

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "scenes" / "demo-two-scale.toml"

__all__ = ["ROOT", "DEMO", "COMPOSE", "Stack", "Api", "free_port", "wait_until", "metric"]


def _compose_cmd() -> list[str]:
    try:
        if subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30).returncode == 0:
            return ["docker", "compose"]
    except (OSError, subprocess.TimeoutExpired):
        pass
    return ["docker-compose"]


COMPOSE = _compose_cmd()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(predicate, timeout_s: float, what: str, every_s: float = 0.25):
    """Poll ``predicate`` until truthy; return its value or fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    last_exc = None
    while time.monotonic() < deadline:
        try:
            value = predicate()
        except (httpx.HTTPError, docker.errors.APIError) as exc:  # a restarting container
            value, last_exc = None, exc
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} (last error: {last_exc!r})")


def metric(text: str, name: str, labels: str = "") -> float | None:
    """The value of ``name{labels}`` in a Prometheus text page (None if absent)."""
    m = re.search(rf"^{re.escape(name + labels)} (\S+)$", text, re.M)
    return float(m.group(1)) if m else None


class Api:
    """REST client of the stack's published API port."""

    def __init__(self, url: str) -> None:
        self.url = url

    def get(self, path: str, **kw) -> httpx.Response:
        return httpx.get(self.url + path, timeout=kw.pop("timeout", 10), **kw)

    def ready(self) -> bool:
        try:
            return self.get("/readyz", timeout=3).status_code == 200
        except httpx.HTTPError:
            return False

    def workers(self) -> int:
        return len(self.get("/v1/workers").json()["data"])

    def submit(self, scene_toml: str) -> str:
        r = httpx.post(self.url + "/v1/runs", content=scene_toml.encode(),
                       headers={"Content-Type": "application/toml"}, timeout=30)
        assert r.status_code == 202, r.text
        return r.json()["id"]

    def run(self, run_id: str) -> dict:
        return self.get(f"/v1/runs/{run_id}").json()

    def curve(self, run_id: str) -> list[dict]:
        r = self.get(f"/v1/runs/{run_id}/curve")
        assert r.status_code == 200, r.text
        return r.json()["points"]

    def metrics(self) -> str:
        return self.get("/metrics").text

    def events(self, run_id: str, after: int = 0, timeout_s: float = 600) -> list[dict]:
        """Follow the run's Server-Sent Events until the server ends the stream (the run finished).

        Returns ``[{"id", "event", "data"}]``; a dropped connection (API restart) is resumed with
        ``Last-Event-ID`` as an SSE client does, until ``timeout_s`` [s].
        """
        out: list[dict] = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                headers = {"Last-Event-ID": str(after)} if after else {}
                with httpx.stream("GET", f"{self.url}/v1/runs/{run_id}/events", headers=headers,
                                  timeout=httpx.Timeout(10, read=60)) as r:
                    assert r.status_code == 200, r.read()
                    frame: dict = {}
                    for line in r.iter_lines():
                        if line == "":
                            if "data" in frame:
                                frame["data"] = json.loads(frame["data"])
                                out.append(frame)
                                after = int(frame["id"])
                            frame = {}
                        elif line.startswith(("id:", "event:", "data:")):
                            k, v = line.split(":", 1)
                            frame[k] = v.strip()
                if self.run(run_id)["state"] in ("completed", "stopped", "failed", "cancelled"):
                    return out
            except httpx.HTTPError:
                time.sleep(1)
        raise AssertionError(f"the events of run {run_id} did not end within {timeout_s} s")


class Stack:
    """One compose project of docker-compose.yml, API published on a free loopback port."""

    def __init__(self, root: Path = ROOT, name: str | None = None) -> None:
        self.root = Path(root)
        self.project = name or f"femdemtest{uuid.uuid4().hex[:8]}"
        self.port = free_port()
        self.env = {**os.environ, "FEMDEM_API_PORT": str(self.port)}
        self.api = Api(f"http://127.0.0.1:{self.port}")
        self.client = docker.from_env(timeout=120)

    # -- compose CLI ---------------------------------------------------------------------------
    def compose(self, *args: str, timeout_s: float = 1200, check: bool = True) -> subprocess.CompletedProcess:
        cmd = [*COMPOSE, "-p", self.project, "-f", str(self.root / "docker-compose.yml"), *args]
        p = subprocess.run(cmd, cwd=self.root, env=self.env, capture_output=True, text=True, timeout=timeout_s)
        if check and p.returncode != 0:
            raise AssertionError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
        return p

    def up(self, workers: int, *, build: bool = False, services: tuple[str, ...] = ()) -> None:
        self.compose("up", "-d", *(["--build"] if build else []), "--scale", f"rve-worker={workers}", *services)

    def scale(self, workers: int) -> None:
        """``up -d --scale rve-worker=N`` without touching the other services."""
        self.compose("up", "-d", "--no-deps", "--no-recreate", "--scale", f"rve-worker={workers}", "rve-worker")

    def down(self) -> None:
        self.compose("down", "-v", "--remove-orphans", "-t", "10", timeout_s=300)

    def logs(self, service: str, tail: int = 200) -> str:
        return self.compose("logs", "--no-color", "--tail", str(tail), service, check=False).stdout

    # -- Docker SDK ----------------------------------------------------------------------------
    def _label(self, service: str | None = None) -> list[str]:
        labels = [f"com.docker.compose.project={self.project}"]
        if service:
            labels.append(f"com.docker.compose.service={service}")
        return labels

    def containers(self, service: str | None = None, all: bool = False) -> list:
        found = self.client.containers.list(all=all, filters={"label": self._label(service)})
        return sorted(found, key=lambda c: c.name)

    def container(self, service: str):
        (c,) = self.containers(service)
        return c

    def network(self):
        (n,) = self.client.networks.list(filters={"label": self._label()})
        return n

    def healthy(self, service: str, n: int | None = None) -> bool:
        cs = self.containers(service)
        for c in cs:
            c.reload()
        return (n is None or len(cs) == n) and bool(cs) and all(
            c.attrs["State"].get("Health", {}).get("Status") == "healthy" for c in cs)

    def wait_ready(self, workers: int, timeout_s: float = 300) -> None:
        """Redis and API healthy, ``workers`` worker containers healthy and registered."""
        wait_until(lambda: self.healthy("redis", 1) and self.healthy("api", 1), timeout_s, "redis and api healthy")
        wait_until(self.api.ready, timeout_s, "GET /readyz = 200 on the published port")
        wait_until(lambda: self.healthy("rve-worker", workers), timeout_s, f"{workers} healthy worker containers")
        wait_until(lambda: self.api.workers() == workers, timeout_s, f"{workers} workers registered")

    def read_file(self, service: str, path: str) -> bytes:
        """A file from a container (``docker cp``)."""
        stream, _ = self.container(service).get_archive(path)
        with tarfile.open(fileobj=io.BytesIO(b"".join(stream))) as tar:
            member = tar.getmembers()[0]
            return tar.extractfile(member).read()

    def leftovers(self) -> dict[str, list[str]]:
        """Containers, networks and volumes of this project that still exist."""
        flt = {"label": self._label()}
        vols = [v.name for v in self.client.volumes.list(filters=flt)]
        vols += [v.name for v in self.client.volumes.list() if v.name.startswith(self.project + "_")
                 and v.name not in vols]
        nets = [n.name for n in self.client.networks.list() if n.name.startswith(self.project + "_")]
        return {"containers": [c.name for c in self.client.containers.list(all=True, filters=flt)],
                "networks": nets, "volumes": vols}
