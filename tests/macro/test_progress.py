"""The progress helper of the long CLI commands: summary line (steps, wall time, core-seconds) in a
pipe, core-seconds including the worker children, no-op without an active bar."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap

from femdem_protocol import progress

SCRIPT = textwrap.dedent("""
    import subprocess, sys, time
    from femdem_protocol.progress import advance, command_progress, log
    child = ("import time\\nt = time.process_time()\\n"
             "while time.process_time() - t < 0.5: pass\\nprint(time.process_time())")
    with command_progress("demo", 3, unit="cases") as bar:
        for k in range(3):
            cpu = float(subprocess.run([sys.executable, "-c", child], capture_output=True, text=True).stdout)
            log(f"case {k}: child cpu {cpu:.3f}")
            time.sleep(0.1)
            advance(info=f"case {k}", steps=10 * (k + 1))
""")
LINE = re.compile(r"demo completed: (\d+) steps \((\d+)/(\d+) cases\), wall time ([\d.]+) s, core-seconds ([\d.]+)")


def test_summary_line_in_a_pipe_counts_children_cpu():
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    child = [float(m.group(1)) for m in map(re.compile(r"case \d: child cpu ([\d.]+)").fullmatch, lines) if m]
    assert len(child) == 3 and len(lines) == 4, p.stderr  # 3 logged lines + the summary: no bar redraws
    m = LINE.fullmatch(lines[-1])
    assert m, lines[-1]
    steps, done, total, wall, core = m.groups()
    assert (int(steps), int(done), int(total)) == (60, 3, 3)
    assert float(wall) >= 3 * 0.1 + sum(child) * 0.9  # the children run one after the other
    assert float(core) >= sum(child) - 0.05  # their CPU time is counted (RUSAGE_CHILDREN)


def test_without_an_active_bar_nothing_happens():
    assert progress.current() is None
    progress.advance(info="x", steps=5)  # no error, no output
    progress.log("x")
    assert progress.run_events() is None


def test_failure_still_prints_the_summary(capsys):
    from rich.console import Console

    con = Console(stderr=True)
    try:
        with progress.command_progress("boom", 2, console=con) as bar:
            bar.advance()
            raise RuntimeError("stop")
    except RuntimeError:
        pass
    err = capsys.readouterr().err
    assert re.search(r"boom failed: 1 steps \(1/2 cases\), wall time [\d.]+ s, core-seconds [\d.]+", err), err
    assert progress.current() is None
