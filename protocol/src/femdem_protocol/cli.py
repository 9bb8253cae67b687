"""The ``femdem`` command line.

The command lives in the protocol package because every image has it: the worker image carries
only ``femdem-protocol`` and ``femdem-rve``, the driver image all three. Each sub-command imports
its implementation lazily and says which package is missing if it is not installed.

Exit status: 0 success, 1 run failure, 2 bad input (invalid scene, bad option).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from .cli_checks import OptionError, check_broker_url, check_out_dir, check_store_url, check_workers
from .scene import SceneError, json_schema, load_scene

__all__ = ["app", "main"]

app = typer.Typer(add_completion=False, no_args_is_help=True, help="femdem: two-scale FEM×DEM for concrete and granular materials.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (results under bench/results/, summarised in docs/).")
reproduce_app = typer.Typer(no_args_is_help=True, help="Regenerate the paper's studies.")
app.add_typer(bench_app, name="bench")
app.add_typer(reproduce_app, name="reproduce")

err = Console(stderr=True)
out = Console()


def _impl(module: str, package: str):
    """Import ``module`` or exit 2 naming the distribution that provides it."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            err.print(f"[red]error:[/] this command needs the '{package}' package, which is not installed "
                      f"(pip install ./{'macro' if package == 'femdem-macro' else 'rve-worker'})")
            raise typer.Exit(2) from None
        raise


def _options(*checks) -> None:
    """Run option checks (``lambda: check_workers(w)``, ...); exit 2 naming the first bad option."""
    for check in checks:
        try:
            check()
        except OptionError as exc:
            err.print(f"[red]error:[/] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None


def _load(scene: Path):
    try:
        return load_scene(scene)
    except SceneError as exc:
        for e in exc.errors:
            err.print(f"[red]invalid scene[/] {exc.source}: {e}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None


@app.command()
def validate(scenes: Annotated[list[Path], typer.Argument(help="Scene files (TOML).")]) -> None:
    """Validate scene files; exit 2 if any is invalid, naming each failing field."""
    bad = 0
    for path in scenes:
        try:
            s = load_scene(path)
            out.print(f"[green]ok[/] {path} ({s.kind}, '{s.name}')", highlight=False, soft_wrap=True)
        except SceneError as exc:
            bad += 1
            for e in exc.errors:
                err.print(f"[red]invalid scene[/] {exc.source}: {e}", highlight=False, soft_wrap=True)
    if bad:
        raise typer.Exit(2)


@app.command()
def schema(output: Annotated[Optional[Path], typer.Option("--out", help="Write to this file instead of stdout.")] = None) -> None:
    """Print (or write) the JSON Schema of scene files."""
    import json

    text = json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
    if output is None:
        sys.stdout.write(text)
    else:
        tmp = output.with_suffix(output.suffix + ".tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(output)
        except OSError as exc:
            if tmp.is_file():
                tmp.unlink()
            err.print(f"[red]error:[/] --out: cannot write {str(output)!r}: {exc.strerror}", highlight=False)
            raise typer.Exit(2) from None
        out.print(f"wrote {output}")


@app.command()
def run(
    scene: Annotated[Path, typer.Argument(help="Scene file (TOML).")],
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="Results folder (default: a new folder under out/).")] = None,
    workers: Annotated[int, typer.Option(help="Local worker processes (0 = in-process; default = cores).")] = -1,
    store: Annotated[str, typer.Option(help="Snapshot store URL: local:PATH or redis://HOST:PORT/DB.")] = "",
    broker: Annotated[str, typer.Option(help="Broker URL to bind (default: a free loopback port).")] = "",
) -> None:
    """Run a scene on the embedded default (local worker processes and a local snapshot store).

    Every option and the scene (with the files it names) are checked before the results folder
    is created: bad input exits 2 naming the option or field, with nothing written.
    """
    _options(lambda: check_workers(workers), lambda: check_store_url(store), lambda: check_broker_url(broker),
             lambda: check_out_dir(out_dir))
    s = _load(scene)
    mod = _impl("femdem_macro.run", "femdem-macro")
    raise typer.Exit(mod.run_cli(s, scene, out_dir=out_dir, workers=workers, store=store, broker=broker))


@app.command()
def worker(
    broker: Annotated[str, typer.Option(help="Broker URL, e.g. tcp://HOST:5555.")] = "tcp://127.0.0.1:5555",
    store: Annotated[str, typer.Option(help="Snapshot store URL: local:PATH or redis://HOST:PORT/DB.")] = "local:out/store",
    threads: Annotated[int, typer.Option(help="Compute threads (jobs run at once).")] = 1,
    name: Annotated[Optional[str], typer.Option(help="Worker name (default: host-pid-random).")] = None,
    health_file: Annotated[str, typer.Option(help="File touched every heartbeat for liveness probes ('' = none).")]
    = "/tmp/femdem-worker.alive",
    keys: Annotated[Optional[str], typer.Option(help="CURVE key directory written by 'femdem keys' (default: $FEMDEM_KEYS_DIR).")] = None,
    key_name: Annotated[Optional[str], typer.Option(help="This worker's keypair in --keys (default: client).")] = None,
    insecure: Annotated[bool, typer.Option("--insecure", help="Connect without CURVE (only to a broker started with --insecure).")] = False,
) -> None:
    """Run one stateless DEM worker that serves RVE jobs from a broker (until SIGTERM)."""
    from .curve import CurveKeyError

    mod = _impl("femdem_rve.worker", "femdem-rve")
    try:
        code = mod.main(broker=broker, store=store, threads=threads, name=name, health_file=health_file or None,
                        keys=keys, key_name=key_name, insecure=insecure)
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


@app.command()
def serve(
    host: Annotated[str, typer.Option(help="Address to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="HTTP port.")] = 8000,
    data: Annotated[Path, typer.Option(help="Folder where runs are persisted.")] = Path("out/api"),
    workers: Annotated[int, typer.Option(help="Local worker processes to start (0 = none: workers connect; -1 = cores).")] = -1,
    store: Annotated[str, typer.Option(help="Snapshot store URL shared with the workers (default local:DATA/store).")] = "",
    broker: Annotated[str, typer.Option(help="Endpoint bound for workers (tcp://0.0.0.0:5555 for remote ones).")] = "tcp://127.0.0.1:5555",
    keys: Annotated[Optional[str], typer.Option(help="CURVE key directory of the worker port (default: $FEMDEM_KEYS_DIR; none: ephemeral keys for the local workers).")] = None,
    insecure: Annotated[bool, typer.Option("--insecure", help="No CURVE authentication on the worker port (trusted networks only).")] = False,
) -> None:
    """Serve the REST API and dashboard (the API process hosts the macro driver and the broker)."""
    from .curve import CurveKeyError, PortSettingError

    def _port() -> None:
        if not 0 <= port <= 65535:
            raise OptionError("--port", f"must be in 0-65535, got {port}")

    _options(_port, lambda: check_workers(workers), lambda: check_store_url(store), lambda: check_broker_url(broker))

    mod = _impl("femdem_macro.api.serve", "femdem-macro")
    try:
        code = mod.serve(host=host, port=port, data=data, workers=workers, store=store, broker=broker, keys=keys,
                         insecure=insecure)
    except PortSettingError as exc:  # keys, or a FEMDEM_BROKER_* limit
        where = "--keys: " if isinstance(exc, CurveKeyError) else ""
        err.print(f"[red]error:[/] {where}{exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    raise typer.Exit(code)


@app.command()
def keys(
    directory: Annotated[Path, typer.Option("--out", help="Directory to write the keys into (created if missing).")] = Path("keys"),
    client: Annotated[Optional[list[str]], typer.Option("--client", help="Client keypair name (repeatable; default: client).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace existing keypairs (every peer then needs the new files).")] = False,
) -> None:
    """Generate CurveZMQ keys for the broker port: a server keypair and client keypairs (z85 certificates).

    The broker reads server.key_secret and allows every client *.key in the directory; workers read
    server.key and their own NAME.key_secret. Existing keypairs are kept unless --force.
    """
    from .curve import ENV_DIR, CurveKeyError, generate

    try:
        written = generate(directory, clients=client or ["client"], force=force)
    except (CurveKeyError, OSError) as exc:
        err.print(f"[red]error:[/] --out {directory}: {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    for path in written:
        out.print(f"wrote {path}", highlight=False, soft_wrap=True)
    if not written:
        out.print(f"{directory}: the keys exist (--force replaces them)", highlight=False, soft_wrap=True)
    out.print(f"pass them with --keys {directory} or {ENV_DIR}={directory} (femdem serve, femdem worker)",
              highlight=False, soft_wrap=True)


@app.command()
def plot(results: Annotated[Path, typer.Argument(help="A run's results folder.")]) -> None:
    """Draw the standard figures of a run (PNG and PDF) into its folder."""
    mod = _impl("femdem_macro.plots", "femdem-macro")
    raise typer.Exit(mod.plot_cli(results))


def _bench(name: str, quick: bool, module: str, package: str) -> None:
    mod = _impl(module, package)
    raise typer.Exit(mod.bench_cli(name, quick=quick))


@bench_app.command("dem")
def bench_dem(quick: Annotated[bool, typer.Option(help="Reduced version.")] = False) -> None:
    """DEM engine speed: particle-steps per second, contacts per particle, snapshot size."""
    _bench("dem", quick, "femdem_rve.bench", "femdem-rve")


@bench_app.command("service")
def bench_service(quick: Annotated[bool, typer.Option(help="Reduced version.")] = False) -> None:
    """Service overhead, broker throughput and worker speed-up."""
    _bench("service", quick, "femdem_macro.bench", "femdem-macro")


@bench_app.command("accuracy")
def bench_accuracy(quick: Annotated[bool, typer.Option(help="Reduced version.")] = False) -> None:
    """Accuracy against cost of every knob, with a Pareto plot."""
    _bench("accuracy", quick, "femdem_macro.bench", "femdem-macro")


@bench_app.command("hard")
def bench_hard(quick: Annotated[bool, typer.Option(help="Reduced version.")] = False) -> None:
    """The hard numerical cases at full size."""
    _bench("hard", quick, "femdem_macro.bench", "femdem-macro")


@reproduce_app.command("biaxial")
def reproduce_biaxial(quick: Annotated[bool, typer.Option(help="Reduced version (the test suite runs it).")] = False) -> None:
    """The paper's biaxial test: two-scale (smooth, frictional) against pure DEM (Fig. 2)."""
    mod = _impl("femdem_macro.reproduce", "femdem-macro")
    raise typer.Exit(mod.reproduce_cli("biaxial", quick=quick))


@reproduce_app.command("concrete")
def reproduce_concrete(quick: Annotated[bool, typer.Option(help="Reduced version (the test suite runs it).")] = False) -> None:
    """The paper's concrete specimens: compression, tension, grading and loading-rate studies (Figs. 4-7)."""
    mod = _impl("femdem_macro.reproduce", "femdem-macro")
    raise typer.Exit(mod.reproduce_cli("concrete", quick=quick))


def main() -> None:
    """Console entry point."""
    app()
