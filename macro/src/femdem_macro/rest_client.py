"""A small client of the REST API of ``femdem serve``, for :func:`femdem_macro.session.run_scene`.

Standard library only (``urllib``): submit a scene (``POST /v1/runs``), follow the run
(``GET /v1/runs/{id}`` until a final state), and read what the API serves of its results: the
curve (``GET /v1/runs/{id}/curve``), the Gauss-point fields per step (``GET
/v1/runs/{id}/fields/{step}``), the summary, and where the service serves them the run's files
(``GET /v1/runs/{id}/files/{path}``: ``results.json``, ``manifest.json``, ...).
"""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request
from typing import Any

from femdem_protocol.scene import FieldError, SceneError

__all__ = ["ServiceClient", "ServiceError", "FINAL_STATES"]

#: run states after which a run changes no more (``interrupted`` waits for a resume)
FINAL_STATES = frozenset({"completed", "stopped", "failed", "cancelled", "interrupted"})


class ServiceError(RuntimeError):
    """The service refused a request or could not be reached (the message says which)."""


class ServiceClient:
    """The REST API at ``url`` (e.g. ``http://127.0.0.1:8000``); ``token``: its bearer token."""

    def __init__(self, url: str, *, token: str | None = None, timeout_s: float = 30.0) -> None:
        self.url = url.rstrip("/")
        self.token = token
        self.timeout_s = timeout_s

    def _request(
        self, method: str, path: str, body: bytes | None = None, content_type: str = "", *, raw: bool = False
    ) -> Any:
        headers = {"Accept": "application/json" if not raw else "*/*"}
        if content_type:
            headers["Content-Type"] = content_type
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        req = urllib.request.Request(self.url + path, data=body, headers=headers, method=method)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                data = resp.read()
                return data if raw else json.loads(data.decode("utf-8"))
        except urllib.error.HTTPError as exc:
            detail = _detail(exc)
            if exc.code == 422 and isinstance(detail, list):
                errors = [
                    FieldError(str(d.get("loc", "")), str(d.get("msg", ""))) for d in detail if isinstance(d, dict)
                ]
                raise SceneError(errors or [FieldError("", str(detail))], f"{self.url} {method} {path}") from None
            raise ServiceError(f"{method} {self.url}{path}: HTTP {exc.code}: {detail}") from None
        except (urllib.error.URLError, OSError) as exc:
            raise ServiceError(f"{method} {self.url}{path}: {getattr(exc, 'reason', exc)}") from None

    def submit(self, scene: dict[str, Any]) -> dict[str, Any]:
        """Queue a run of ``scene`` (a plain scene dict); returns the run (``RunPublic``: ``id``,
        ``state``, ...). A scene the service refuses raises :class:`SceneError` naming the fields."""
        body = json.dumps(scene, allow_nan=False).encode("utf-8")
        return self._request("POST", "/v1/runs", body, "application/json")

    def get(self, run_id: str) -> dict[str, Any]:
        """The run as the API reports it (``RunPublic``)."""
        return self._request("GET", f"/v1/runs/{run_id}")

    def wait(self, run_id: str, *, timeout_s: float | None = None, poll_s: float = 0.5, on_run=None) -> dict[str, Any]:
        """Poll the run every ``poll_s`` [s] until it is in a final state (:data:`FINAL_STATES`);
        ``on_run(run)`` sees every answer. TimeoutError after ``timeout_s`` [s] (None: no limit)."""
        t0 = time.monotonic()
        while True:
            run = self.get(run_id)
            if on_run is not None:
                on_run(run)
            if run.get("state") in FINAL_STATES:
                return run
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"run {run_id} still {run.get('state')!r} after {timeout_s:g} s")
            time.sleep(poll_s)

    def curve(self, run_id: str) -> list[dict[str, Any]]:
        """The curve's points, one per converged step (``CurvePoint``: step, load_factor,
        axial_strain, deviatoric_stress [Pa], volumetric_strain, newton_iterations, dt, wall_time_s)."""
        return list(self._request("GET", f"/v1/runs/{run_id}/curve")["points"])

    def field_steps(self, run_id: str) -> list[int]:
        """The steps with Gauss-point fields ([] before the run has written results.json)."""
        try:
            return [int(s) for s in self._request("GET", f"/v1/runs/{run_id}/fields")["steps"]]
        except ServiceError as exc:
            if "HTTP 404" in str(exc):
                return []
            raise

    def download(self, run_id: str, path: str) -> bytes | None:
        """The bytes of the run's file ``path`` (``GET /v1/runs/{id}/files/{path}``, e.g.
        ``results.json``); None when the service has no such file, or serves no files."""
        try:
            return self._request("GET", f"/v1/runs/{run_id}/files/{path}", raw=True)
        except ServiceError as exc:
            if "HTTP 404" in str(exc):
                return None
            raise

    def fields(self, run_id: str, step: int) -> dict[str, Any]:
        """Gauss-point fields of converged step ``step``: ``{name: nested list (n_gp, ...)}``."""
        return dict(self._request("GET", f"/v1/runs/{run_id}/fields/{int(step)}")["fields"])


def _detail(exc: urllib.error.HTTPError) -> Any:
    try:
        return json.loads(exc.read().decode("utf-8")).get("detail")
    except (ValueError, AttributeError, OSError):
        return exc.reason
