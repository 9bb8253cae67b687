"""Launch a real uvicorn API process with :class:`SlowExecutor` (for the restart and browser tests).

Usage: ``python tests/api/api_test_server.py --port P --data DIR [--steps N] [--delay S] [--token T]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from api_test_executor import SlowExecutor  # noqa: E402
from femdem_macro.api.config import Settings  # noqa: E402
from femdem_macro.api.serve import run_uvicorn  # noqa: E402


def _fake_workers() -> list[dict]:
    return [{"name": "test-worker-1", "capacity": 2, "inflight": 1}, {"name": "test-worker-2", "capacity": 2, "inflight": 0}]


class _FakeJobs:
    """A metrics source whose job count grows with every call (so throughput is non-zero)."""

    def __init__(self) -> None:
        self.done = 0

    def __call__(self) -> dict:
        self.done += 7
        return {"jobs_total": {"done": self.done, "failed": 0}, "queue_depth": 3,
                "job_latency_seconds": {"count": self.done, "sum": 0.05 * self.done}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--delay", type=float, default=0.1)
    parser.add_argument("--token", default=None)
    parser.add_argument("--real-executor", action="store_true",
                        help="run scenes with femdem_macro.runner.execute (RVEs in-process)")
    args = parser.parse_args(argv)
    settings = Settings(host="127.0.0.1", port=args.port, data_dir=args.data, token=args.token,
                        workers=0 if args.real_executor else -1)
    executor = None if args.real_executor else SlowExecutor(steps=args.steps, delay_s=args.delay)
    return run_uvicorn(settings, executor=executor, workers_source=_fake_workers, metrics_source=_FakeJobs())


if __name__ == "__main__":
    raise SystemExit(main())
