"""docs/api.md's curl commands, run as written against a live ``femdem serve --workers 1``.

Every ```bash block of the page whose first line is a ``curl`` command is run, in page order, with
bash and the shell variables the page sets (``API``, ``TOKEN``, ``RUN``) in a scratch folder that
links the repository's ``scenes/``. An HTML comment just before a block says what to expect:
``<!-- curl-test: expect=409 -->`` (default: a 2xx answer), ``sets=RUN`` (the answer is a run:
its id becomes ``RUN``), ``ends=cancelled`` (an event stream's last state; default ``completed``).
A refusal's ```json block right after the command must be the server's answer (run ids aside). Each command must exit 0 with the expected HTTP status; every operation of
the OpenAPI document must have an example.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from api_test_helpers import ROOT
from ready_helpers import free_port, wait_ready

FEMDEM = Path(sys.executable).with_name("femdem")
DOC = ROOT / "docs" / "api.md"
TOKEN = "doc-test-token"
STATUS_MARK = "__HTTP_STATUS__"


@dataclass
class Example:
    line: int
    command: str
    expect: int | None  # None: any 2xx
    sets_run: bool
    answer: str | None = None  # the ```json block right after it, if any
    ends: str = "completed"  # the last state an event stream gives

    @property
    def method(self) -> str:
        m = re.search(r"-X\s+([A-Z]+)", self.command)
        return m.group(1) if m else "GET"

    @property
    def path(self) -> str:
        m = re.search(r'"\$API(/[^"?]*)', self.command)
        assert m, f"docs/api.md:{self.line}: no \"$API/...\" URL in {self.command!r}"
        return m.group(1)


def doc_examples(text: str) -> list[Example]:
    """The page's curl blocks with the expectations of the comment before each."""
    out: list[Example] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() in ("```bash", "```console"):
            start = i
            body = []
            i += 1
            while lines[i].strip() != "```":
                body.append(lines[i])
                i += 1
            first = body[0].strip().removeprefix("$ ") if body else ""
            if first.startswith("curl "):
                mark = lines[start - 1].strip() if start > 0 else ""
                opts = dict(re.findall(r"(\w+)=(\w+)", mark)) if mark.startswith("<!-- curl-test:") else {}
                command = "\n".join(b.removeprefix("$ ") for b in body)
                j = i + 1
                while j < len(lines) and not lines[j].strip():
                    j += 1
                answer = None
                if j < len(lines) and lines[j].strip() == "```json":
                    end = lines.index("```", j + 1)
                    answer = "\n".join(lines[j + 1:end])
                out.append(Example(start + 1, command, int(opts["expect"]) if "expect" in opts else None,
                                   opts.get("sets") == "RUN", answer, opts.get("ends", "completed")))
        i += 1
    return out


def test_the_page_has_examples_of_every_kind() -> None:
    examples = doc_examples(DOC.read_text())
    assert len(examples) >= 30
    assert any(e.sets_run for e in examples) and any(e.expect == 409 for e in examples)
    for needle in ("/docs", "/openapi.json", "FEMDEM_API_TOKEN", "Authorization: Bearer"):
        assert needle in DOC.read_text(), needle
    assert "docs/api.md" in (ROOT / "README.md").read_text()


@pytest.fixture
def live_serve(tmp_path: Path):
    if not FEMDEM.exists():
        pytest.skip(f"{FEMDEM} not installed")
    if shutil.which("curl") is None:
        pytest.skip("curl is not installed")
    port = free_port()
    log_path = tmp_path / "serve.log"
    log = open(log_path, "wb")
    env = {**os.environ, "FEMDEM_API_TOKEN": TOKEN}
    proc = subprocess.Popen(
        [str(FEMDEM), "serve", "--port", str(port), "--data", str(tmp_path / "data"), "--workers", "1",
         "--broker", "tcp://127.0.0.1:*"],
        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, proc, timeout_s=90, what="femdem serve", log_path=log_path)
        yield url
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        log.close()


def _same_but_ids(a: str, b: str) -> bool:
    """Equal JSON, once run ids (16 hex digits) are blanked."""
    def norm(t: str):
        return json.loads(re.sub(r"\b[0-9a-f]{16}\b", "ID", t))
    return norm(a) == norm(b)


def _covered(paths: dict, examples: list[Example]) -> list[str]:
    missing = []
    for template, item in paths.items():
        pattern = re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$")
        for method in item:
            if not any(e.method == method.upper() and pattern.match(e.path.replace("$RUN", "r")) for e in examples):
                missing.append(f"{method.upper()} {template}")
    return missing


@pytest.mark.timeout(600)
def test_the_curl_examples_against_femdem_serve(live_serve: str, tmp_path: Path) -> None:
    examples = doc_examples(DOC.read_text())
    work = tmp_path / "work"
    work.mkdir()
    (work / "scenes").symlink_to(ROOT / "scenes")
    env = {**os.environ, "API": live_serve, "TOKEN": TOKEN, "RUN": "none-yet"}
    # the page's commands as they are; curl is made to print the status after the body
    prelude = f"set -u\ncurl() {{ command curl \"$@\" -w '\\n{STATUS_MARK}%{{http_code}}\\n'; }}\n"
    transcript = []
    for ex in examples:
        done = subprocess.run(["bash", "-c", prelude + ex.command], cwd=work, env=env, capture_output=True,
                              text=True, timeout=300)
        where = f"docs/api.md:{ex.line}: {ex.command.splitlines()[0]}"
        assert done.returncode == 0, f"{where}\nexit {done.returncode}\n{done.stderr}"
        body, _, status_line = done.stdout.rstrip("\n").rpartition(STATUS_MARK)
        status = int(status_line)
        transcript.append((ex.line, status))
        if ex.expect is None:
            assert 200 <= status < 300, f"{where}\nHTTP {status}\n{body[-2000:]}"
        else:
            assert status == ex.expect, f"{where}\nHTTP {status} (wanted {ex.expect})\n{body[-2000:]}"
            if status >= 400:
                assert "detail" in json.loads(body), f"{where}: {body}"
                if ex.answer is not None:  # the refusal the page shows is the one the server gives
                    assert _same_but_ids(body, ex.answer), f"{where}\nserver: {body}\npage:   {ex.answer}"
        if ex.sets_run:
            env["RUN"] = json.loads(body)["id"]
        if "/events" in ex.path:  # the stream ran to the run's end
            states = re.findall(r'"type":"state","state":"(\w+)"', body)
            assert states and states[-1] == ex.ends, f"{where}: {states}"
    # the files the commands downloaded are what they claim to be
    assert (work / "newton.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((work / "results.json").read_text())["format"] == "femdem-results/1"
    assert (work / "curve.csv").read_text().startswith("step,load_factor,axial_strain,deviatoric_stress_Pa")
    assert (work / "fields-3.csv").read_text().startswith("gauss_point,x_m,y_m,")
    with zipfile.ZipFile(work / "run.zip") as zf:
        assert zf.testzip() is None and any(n.endswith("paraview/macro.pvd") for n in zf.namelist())
    # every operation of the OpenAPI document has an example; the OpenAPI page answers
    openapi = json.loads((work / "openapi.json").read_text())
    assert _covered(openapi["paths"], examples) == []
    assert httpx.get(live_serve + "/docs").status_code == 200
    assert any(s == 409 for _, s in transcript)
    assert sum(ex.answer is not None and (ex.expect or 200) >= 400 for ex in examples) >= 4
