"""``python -m femdem_rve.worker --broker tcp://HOST:PORT --store URL``."""

from __future__ import annotations

import argparse
import logging

from femdem_protocol.curve import CurveKeyError

from . import DEFAULT_HEALTH_FILE, main


def cli(argv: list[str] | None = None) -> None:
    """Parse the command line and run :func:`femdem_rve.worker.main`."""
    p = argparse.ArgumentParser(prog="python -m femdem_rve.worker", description="femdem RVE worker")
    p.add_argument("--broker", required=True, help="broker backend endpoint, tcp://HOST:PORT")
    p.add_argument("--store", default=None, help="redis://HOST:PORT/0 or local:/path")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--prefetch", type=int, default=1)
    p.add_argument("--name", default=None)
    p.add_argument("--heartbeat-s", type=float, default=1.0)
    p.add_argument("--liveness", type=int, default=3)
    p.add_argument("--grace-s", type=float, default=30.0)
    p.add_argument("--extra-kinds", action="append", default=[], help="test-only job-kind module")
    p.add_argument(
        "--trial-ttl-s", type=float, default=24 * 3600.0, help="expiry of trial snapshots in Redis [s]; 0: never"
    )
    p.add_argument(
        "--health-file", default=DEFAULT_HEALTH_FILE, help="file touched every heartbeat (liveness probe); '' for none"
    )
    p.add_argument(
        "--result-delay-s",
        type=float,
        default=0.005,
        help="longest wait of a result while more jobs are queued [s]; 0: send at once",
    )
    p.add_argument(
        "--write-behind",
        action="store_true",
        help="write trial snapshots in a writer thread, beside the next job (default: "
        "in the compute thread; helps only where a core is free)",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        default=None,
        help="stop (gracefully) when this process is no longer the worker's parent: local "
        "workers of a driver that died without stopping them do not outlive it",
    )
    p.add_argument(
        "--keys",
        default=None,
        help="CURVE key directory written by 'femdem keys' (default: $FEMDEM_KEYS_DIR or the FEMDEM_CURVE_* variables)",
    )
    p.add_argument("--key-name", default=None, help="this worker's keypair in --keys (default: client)")
    p.add_argument("--insecure", action="store_true", help="connect without CURVE (broker started with --insecure)")
    p.add_argument("--no-warmup", action="store_true")
    p.add_argument("--log-level", default="WARNING")
    a = p.parse_args(argv)
    logging.basicConfig(level=a.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        code = main(
            a.broker,
            a.store,
            threads=a.threads,
            prefetch=a.prefetch,
            name=a.name,
            heartbeat_s=a.heartbeat_s,
            liveness=a.liveness,
            grace_s=a.grace_s,
            extra_kinds=a.extra_kinds,
            warmup=not a.no_warmup,
            trial_ttl_s=a.trial_ttl_s or None,
            health_file=a.health_file or None,
            result_delay_s=a.result_delay_s,
            write_behind=a.write_behind,
            parent_pid=a.parent_pid,
            keys=a.keys,
            key_name=a.key_name,
            insecure=a.insecure,
        )
    except CurveKeyError as exc:
        p.error(str(exc))
    raise SystemExit(code)


if __name__ == "__main__":
    cli()
