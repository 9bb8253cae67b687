"""Helpers of the run-level service tests: a reduced demo scene and result comparison."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

from femdem_protocol.scene import parse_scene
from ready_helpers import free_port, wait_ready

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "scenes" / "demo-two-scale.toml"

__all__ = ["ROOT", "small_scene_dict", "small_scene", "curves_and_P", "assert_same_results", "wait_until",
           "start_worker", "stop_process", "free_port", "ServeProcess", "session_keys_dir"]


def small_scene_dict(n_grains: int = 60) -> dict:
    """scenes/demo-two-scale.toml reduced: ``n_grains`` grains, top displacement -1 mm in 2 steps, no files."""
    d = tomllib.loads(DEMO.read_text(encoding="utf-8"))
    d["name"] = "demo-two-scale-small"
    d["material"]["n_grains"] = n_grains
    for bc in d["macro"]["displacements"]:
        if bc["face"] == "top":
            bc["uy"] = -0.001
    d["solver"]["macro"].update(initial_increment=0.5, max_increment=0.5)
    d["output"] = {**d.get("output", {}), "figures": False, "vtk": False}
    return d


def small_scene(n_grains: int = 60):
    """The validated reduced scene (see :func:`small_scene_dict`)."""
    return parse_scene(small_scene_dict(n_grains), source="small demo")


def curves_and_P(out_dir: Path) -> tuple[dict, list]:
    """(curve, per-step Gauss-point P) of a run's results.json."""
    doc = json.loads((Path(out_dir) / "results.json").read_text())
    return doc["curve"], [s["gauss"]["P"] for s in doc["steps"]]


def assert_same_results(a: Path, b: Path) -> None:
    """results.json curves and per-step Gauss-point P of two runs are bitwise equal (floats via JSON repr)."""
    ca, pa = curves_and_P(a)
    cb, pb = curves_and_P(b)
    assert len(pa) == len(pb) >= 2, (len(pa), len(pb))
    assert ca == cb, f"curves differ:\n{ca}\n{cb}"
    for k, (x, y) in enumerate(zip(pa, pb)):
        assert x == y, f"Gauss-point P differ at step {k + 1}"


def wait_until(predicate, timeout_s: float, what: str, every_s: float = 0.05):
    """Poll ``predicate`` until truthy; return its value or fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


_KEYS: list[Path] = []


def session_keys_dir() -> Path:
    """One CURVE key directory for this test session (``femdem keys``' format), shared by every
    ``femdem serve`` and ``femdem worker`` started here through ``FEMDEM_KEYS_DIR``, as in docker-compose."""
    if not _KEYS:
        import tempfile

        from femdem_protocol.curve import generate

        d = Path(tempfile.mkdtemp(prefix="femdem-test-keys-"))
        generate(d)
        _KEYS.append(d)
    return _KEYS[0]


def start_worker(broker_url: str, store_url: str, *extra: str, env: dict | None = None,
                 log: Path | None = None) -> subprocess.Popen:
    """A ``femdem worker`` process (the CLI entry point, as in docker-compose; the session's keys
    unless ``--insecure`` is among ``extra``)."""
    cmd = [sys.executable, "-c", "from femdem_protocol.cli import main; main()", "worker",
           "--broker", broker_url, "--store", store_url, *extra]
    out = open(log, "ab") if log else subprocess.DEVNULL
    keys = {} if "--insecure" in extra else {"FEMDEM_KEYS_DIR": str(session_keys_dir())}
    return subprocess.Popen(cmd, env={**os.environ, **keys, **(env or {})}, stdout=out, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def stop_process(p: subprocess.Popen, timeout_s: float = 15.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout_s``."""
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class ServeProcess:
    """A real ``femdem serve`` process (CLI entry point, real executor, its own broker)."""

    def __init__(self, data: Path, store_url: str, *, workers: int, port: int | None = None,
                 broker_port: int | None = None) -> None:
        self.data, self.store_url, self.workers = Path(data), store_url, workers
        self.port = port or free_port()
        self.broker_port = broker_port or free_port()
        self.proc: subprocess.Popen | None = None
        self.log_path = self.data.parent / f"serve-{self.port}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def broker_url(self) -> str:
        return f"tcp://127.0.0.1:{self.broker_port}"

    def start(self, timeout_s: float = 60.0) -> "ServeProcess":
        cmd = [sys.executable, "-c", "from femdem_protocol.cli import main; main()", "serve",
               "--port", str(self.port), "--data", str(self.data), "--workers", str(self.workers),
               "--broker", self.broker_url, "--store", self.store_url]
        self.proc = subprocess.Popen(cmd, stdout=open(self.log_path, "ab"), stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL,
                                     env={**os.environ, "FEMDEM_KEYS_DIR": str(session_keys_dir())})
        wait_ready(self.url, self.proc, timeout_s=timeout_s, what="femdem serve", log_path=self.log_path,
                   on_timeout=self.kill)
        return self

    def kill(self) -> None:
        """SIGKILL (no shutdown handler runs)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    def stop(self) -> None:
        """SIGTERM: uvicorn stops, the broker and the local workers with it."""
        if self.proc is not None:
            stop_process(self.proc, 30.0)


def probe(sock, timeout_s: float = 30.0):
    """Send a message with an unknown op and a fresh id on the ZeroMQ socket ``sock``; return the
    peer's Error reply, which comes once its socket loop has handled everything sent before it on
    this connection. No reply within ``timeout_s`` (s) fails: the peer's loop is not serving."""
    import uuid

    import msgpack
    from femdem_protocol.messages import Error
    from femdem_protocol.wire import decode_many

    rid = f"probe-{uuid.uuid4().hex}"
    sock.send_multipart([msgpack.packb({"op": "probe", "v": [2, 0], "id": rid})])
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if sock.poll(100):
            for msg, _ in decode_many(sock.recv_multipart()):
                if isinstance(msg, Error) and msg.id == rid:
                    return msg
    raise AssertionError(f"no answer to the probe within {timeout_s} s: the peer's loop is not serving")
