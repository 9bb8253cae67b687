"""The standalone broker runs without the API's dependencies (issue 19 point 5).

``femdem_protocol.broker`` needs only the protocol, pyzmq and msgpack: imported (and run, and
started through ``femdem broker``) in a process where FastAPI, scipy, matplotlib, numba and the
macro, RVE and studies packages cannot be imported at all, it works and never tries to import them.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import zmq

from femdem_protocol.messages import Error
from run_helpers import free_port, probe

pytestmark = pytest.mark.timeout(120)

HEAVY = ("fastapi", "scipy", "matplotlib", "numba", "femdem_macro", "femdem_rve", "femdem_studies")

# Run in a fresh interpreter: a finder placed first on sys.meta_path refuses every HEAVY module and
# records the attempt, then the broker is imported, started and stopped, and `femdem broker` is
# parsed up to its option check (exit 2).
_PROBE = textwrap.dedent("""
    import json, sys
    HEAVY = {heavy!r}
    attempts = []

    class Refuse:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in HEAVY:
                attempts.append(name)
                raise ModuleNotFoundError(f"No module named {{name!r}} (refused)", name=name)
            return None

    sys.meta_path.insert(0, Refuse())
    from femdem_protocol.broker import Broker, BrokerConfig
    broker = Broker("inproc://front", "inproc://back", BrokerConfig(heartbeat_s=0.05)).start()
    alive = broker.alive
    broker.stop()
    from femdem_protocol.cli import app
    try:
        app(["broker", "--max-capacity", "0"])
        code = None
    except SystemExit as exc:
        code = exc.code
    print(json.dumps({{"alive": alive, "attempts": attempts, "exit": code,
                       "loaded": sorted(m for m in sys.modules if m.split(".")[0] in HEAVY)}}))
""")


def test_broker_imports_and_runs_without_the_api_dependencies() -> None:
    done = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY)], capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode()
    report = json.loads(done.stdout.decode().splitlines()[-1])
    assert report == {"alive": True, "attempts": [], "exit": 2, "loaded": []}, report
    assert "--max-capacity must be >= 1" in done.stderr.decode()


def test_python_m_broker_imports_none_of_them() -> None:
    code = ("import sys, runpy; sys.argv = ['x', '--help']\n"
            "try:\n    runpy.run_module('femdem_protocol.broker', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().splitlines()[-1] == "[]"
    assert "--frontend" in done.stdout.decode()  # the broker's own --help


def test_femdem_broker_serves(tmp_path: Path) -> None:
    """``femdem broker`` (the installed command) binds both ports and answers on them."""
    exe = shutil.which("femdem", path=str(Path(sys.executable).parent))
    assert exe, "the femdem command is not installed (pip install -e ./protocol)"
    front, back = free_port(), free_port()
    log = open(tmp_path / "broker.log", "wb")
    proc = subprocess.Popen([exe, "broker", "--frontend", f"tcp://127.0.0.1:{front}", "--backend",
                             f"tcp://127.0.0.1:{back}", "--insecure"], stdout=log, stderr=subprocess.STDOUT)
    socks = []
    try:
        for port in (front, back):
            sock = zmq.Context.instance().socket(zmq.DEALER)
            sock.setsockopt(zmq.LINGER, 0)
            sock.connect(f"tcp://127.0.0.1:{port}")
            socks.append(sock)
            assert isinstance(probe(sock, 60), Error)  # the loop answers on this port
        assert proc.poll() is None
    finally:
        for sock in socks:
            sock.close(0)
        proc.terminate()
        proc.wait(15)
        log.close()
    assert "clients at tcp://127.0.0.1:%d" % front in (tmp_path / "broker.log").read_text()


def test_femdem_broker_refuses_to_start_without_keys(tmp_path: Path) -> None:
    exe = shutil.which("femdem", path=str(Path(sys.executable).parent))
    assert exe
    env = {k: v for k, v in os.environ.items() if not k.startswith("FEMDEM_")}
    done = subprocess.run([exe, "broker", "--frontend", "tcp://127.0.0.1:*", "--backend", "tcp://127.0.0.1:*"],
                          capture_output=True, timeout=60, env=env, cwd=tmp_path)
    assert done.returncode == 2
    assert "needs CURVE keys" in done.stderr.decode()
