"""Helpers shared by the API tests (kept out of conftest so tests can import them)."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi.testclient import TestClient
from ready_helpers import free_port, wait_ready

__all__ = ["ROOT", "PLATE", "wait_for_state"]

ROOT = Path(__file__).resolve().parents[2]
PLATE = ROOT / "scenes" / "elastic-plate-neo-hookean.toml"


def wait_for_state(client: TestClient, run_id: str, states: set[str], timeout_s: float = 10.0) -> dict:
    """Poll the run until it reaches one of ``states``; return its last view."""
    deadline = time.monotonic() + timeout_s
    while True:
        run = client.get(f"/v1/runs/{run_id}").json()
        if run["state"] in states:
            return run
        if time.monotonic() > deadline:
            raise AssertionError(f"run {run_id} stuck in {run['state']} (wanted {states})")
        time.sleep(0.02)


class ApiProcess:
    """A real uvicorn process serving the API with the slow test executor (``api_test_server.py``)."""

    def __init__(self, data: Path, port: int | None = None, steps: int = 40, delay_s: float = 0.1,
                 token: str | None = None, real_executor: bool = False):
        self.data = data
        self.port = port or free_port()
        self.steps = steps
        self.delay_s = delay_s
        self.token = token
        self.real_executor = real_executor  # femdem_macro.runner.execute, in-process RVEs
        self.proc = None
        self.log_path = data.parent / f"api-{self.port}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 30.0) -> "ApiProcess":
        """Start the process and wait until ``/readyz`` answers 200."""
        import subprocess
        import sys

        cmd = [sys.executable, str(Path(__file__).with_name("api_test_server.py")), "--port", str(self.port),
               "--data", str(self.data), "--steps", str(self.steps), "--delay", str(self.delay_s)]
        if self.token:
            cmd += ["--token", self.token]
        if self.real_executor:
            cmd += ["--real-executor"]
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT)
        wait_ready(self.url, self.proc, timeout_s=timeout_s, what="API process", log_path=self.log_path,
                   on_timeout=self.stop)
        return self

    def kill(self) -> None:
        """SIGKILL: no shutdown handler runs."""
        import signal

        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)
        self.log.close()

    def stop(self) -> None:
        """SIGTERM (graceful), then SIGKILL if it does not exit."""
        import subprocess

        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if not self.log.closed:
            self.log.close()
