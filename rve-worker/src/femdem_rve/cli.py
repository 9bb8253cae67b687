"""The RVE package's ``femdem`` sub-command: ``worker``.

Registered in the entry-point group ``femdem.commands`` (``rve-worker/pyproject.toml``) and added
to the ``femdem`` command of :mod:`femdem_protocol.cli` when it runs. Exit status: the worker's
(0 after a clean stop), 1 if it cannot start (store, broker URL), 2 for bad keys.
"""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console

from femdem_protocol.curve import CurveKeyError

__all__ = ["worker"]

err = Console(stderr=True)


def worker(
    broker: Annotated[str, typer.Option(help="Broker URL, e.g. tcp://HOST:5555.")] = "tcp://127.0.0.1:5555",
    store: Annotated[
        str, typer.Option(help="Snapshot store URL: local:PATH or redis://HOST:PORT/DB.")
    ] = "local:out/store",
    threads: Annotated[int, typer.Option(help="Compute threads (jobs run at once).")] = 1,
    name: Annotated[str | None, typer.Option(help="Worker name (default: host-pid-random).")] = None,
    health_file: Annotated[
        str, typer.Option(help="File touched every heartbeat for liveness probes ('' = none).")
    ] = "/tmp/femdem-worker.alive",
    keys: Annotated[
        str | None, typer.Option(help="CURVE key directory written by 'femdem keys' (default: $FEMDEM_KEYS_DIR).")
    ] = None,
    key_name: Annotated[str | None, typer.Option(help="This worker's keypair in --keys (default: client).")] = None,
    insecure: Annotated[
        bool, typer.Option("--insecure", help="Connect without CURVE (only to a broker started with --insecure).")
    ] = False,
) -> None:
    """Run one stateless DEM worker that serves RVE jobs from a broker (until SIGTERM)."""
    # imported when the worker runs: it loads numba and the DEM engine, which `femdem --help`
    # (that lists this command) need not
    from femdem_rve.worker import main as worker_main

    try:
        code = worker_main(
            broker=broker,
            store=store,
            threads=threads,
            name=name,
            health_file=health_file or None,
            keys=keys,
            key_name=key_name,
            insecure=insecure,
        )
    except CurveKeyError as exc:
        err.print(f"[red]error:[/] --keys: {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    except Exception as exc:  # noqa: BLE001 - start-up failures (store, broker URL) get one clear line
        ours = type(exc).__module__.split(".")[0] in ("redis", "zmq", "femdem_protocol")
        if not (ours or isinstance(exc, (OSError, ValueError, RuntimeError))):
            raise
        err.print(f"[red]error:[/] the worker cannot start: {type(exc).__name__}: {exc}", highlight=False)
        raise typer.Exit(1) from None
    raise typer.Exit(code)
