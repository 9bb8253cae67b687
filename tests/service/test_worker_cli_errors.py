"""`femdem worker` refuses a store it cannot reach with one clear line, not a traceback."""
from __future__ import annotations

import subprocess
import sys

from ready_helpers import free_port


def test_worker_with_unreachable_redis_exits_1_naming_the_cause():
    port = free_port()  # nothing listens there
    r = subprocess.run([sys.executable, "-m", "femdem_protocol", "worker", "--broker", "tcp://127.0.0.1:5999",
                        "--store", f"redis://127.0.0.1:{port}/0", "--health-file", ""],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert "the worker cannot start" in r.stderr and "Connection refused" in r.stderr
    assert "Traceback" not in r.stderr
