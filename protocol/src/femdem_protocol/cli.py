"""The ``femdem`` command line.

The command lives in the protocol package because every image has it: the worker image carries
only ``femdem-protocol`` and ``femdem-rve``, the driver image all three. The protocol's own
sub-commands are here (``validate``, ``schema``, ``keys``, ``broker``); the others are plug-ins
that their packages register in the entry-point group ``femdem.commands`` (``run``, ``serve``,
``plot``: femdem-macro; ``worker``: femdem-rve; ``bench``, ``reproduce``: femdem-studies), so
that this package imports none of them. An entry point's object is a ``typer.Typer`` (added
with ``app.add_typer(obj, name=<entry point name>)``) or a function (added with
``app.command(name=<entry point name>)(obj)``); it is loaded only when its command runs (or
``femdem --help`` lists it), so a broken or slow plug-in costs the other commands nothing. A
known command whose package is not installed exits 2 naming the package to install.

Exit status: 0 success, 1 run failure, 2 bad input (invalid scene, bad option, missing package).
"""

from __future__ import annotations

import json
import sys
from difflib import get_close_matches
from importlib.metadata import EntryPoint, PackageNotFoundError, entry_points
from importlib.metadata import version as package_version
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from typer.core import TyperGroup
from typer.main import get_group

from . import __version__
from . import broker as broker_service
from .curve import ENV_DIR, CurveKeyError, generate
from .scene import SceneError, json_schema, load_scene
from .scene_checks import scene_checks

__all__ = ["COMMANDS_GROUP", "PLUGIN_PROVIDERS", "app", "main", "version_text"]

COMMANDS_GROUP = "femdem.commands"
"""Entry-point group of the sub-commands that other packages add to ``femdem``."""

PLUGIN_PROVIDERS: dict[str, tuple[str, str]] = {
    "run": ("femdem-macro", "./macro"),
    "serve": ("femdem-macro", "./macro"),
    "plot": ("femdem-macro", "./macro"),
    "worker": ("femdem-rve", "./rve-worker"),
    "export": ("femdem-rve", "./rve-worker"),
    "bench": ("femdem-studies", "./studies"),
    "reproduce": ("femdem-studies", "./studies"),
}
"""The plug-in sub-commands of the femdem distributions: command -> (distribution, source folder
to ``pip install``), named in the error when the distribution is not installed."""

err = Console(stderr=True)
out = Console()


def _as_command(name: str, obj: Any) -> Any:
    """The click command of an entry point's object: a ``typer.Typer`` becomes a group, a function
    a command, both named ``name`` (what ``app.add_typer`` / ``app.command`` would make)."""
    holder = typer.Typer()
    if isinstance(obj, typer.Typer):
        holder.add_typer(obj, name=name)
    elif callable(obj):
        holder.command(name=name)(obj)
    else:
        raise TypeError(
            f"{COMMANDS_GROUP} entry point {name!r} is a {type(obj).__name__}, neither a typer.Typer nor a function"
        )
    return get_group(holder).commands[name]


def _not_installed(name: str, distribution: str) -> Any:
    """A stand-in for a plug-in command whose distribution is missing: it accepts any arguments
    and exits 2 naming the distribution and the folder to install it from."""
    folder = next((f for d, f in PLUGIN_PROVIDERS.values() if d == distribution), distribution)

    def missing() -> None:
        err.print(
            f"[red]error:[/] this command needs the '{distribution}' package, which is not installed "
            f"(pip install {folder})"
        )
        raise typer.Exit(2)

    holder = typer.Typer()
    holder.command(
        name=name,
        help=f"(not installed: needs the '{distribution}' package)",
        add_help_option=False,
        context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
    )(missing)
    return get_group(holder).commands[name]


def _unloadable(name: str, error: Exception) -> Any:
    """A stand-in for a plug-in that fails to load: ``femdem --help`` still lists it (and every
    other command), running it raises the load error."""

    def broken() -> None:
        raise error

    holder = typer.Typer()
    holder.command(
        name=name,
        help=f"(cannot be loaded: {type(error).__name__}: {error})",
        add_help_option=False,
        context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
    )(broken)
    return get_group(holder).commands[name]


def _load_plugin(ep: EntryPoint) -> Any:
    """The command of an installed entry point; a stand-in that exits 2 if its own module cannot be
    found (the distribution's metadata outlived its files). Any other error while loading it is
    the plug-in's bug: it is raised when the command runs."""
    try:
        return _as_command(ep.name, ep.load())
    except ModuleNotFoundError as exc:
        if exc.name and ep.module.startswith(exc.name):
            distribution = ep.dist.name if ep.dist is not None else PLUGIN_PROVIDERS.get(ep.name, (ep.module,))[0]
            return _not_installed(ep.name, distribution)
        return _unloadable(ep.name, exc)
    except Exception as exc:  # noqa: BLE001 - any plug-in bug: raised when its command runs
        return _unloadable(ep.name, exc)


class PluginGroup(TyperGroup):
    """The ``femdem`` group: its own commands, then the ``femdem.commands`` plug-ins (loaded on first
    use) and stand-ins for the known plug-ins that are not installed."""

    _plugins: dict[str, EntryPoint] | None = None

    def _registered(self) -> dict[str, EntryPoint]:
        """The installed ``femdem.commands`` entry points by command name (read once per invocation)."""
        if self._plugins is None:
            self._plugins = {ep.name: ep for ep in entry_points(group=COMMANDS_GROUP)}
        return self._plugins

    def list_commands(self, ctx: Any) -> list[str]:
        own = super().list_commands(ctx)
        others = (set(self._registered()) | set(PLUGIN_PROVIDERS)) - set(own)
        return [*own, *sorted(others)]

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        command = super().get_command(ctx, cmd_name)
        if command is not None:
            return command
        ep = self._registered().get(cmd_name)
        if ep is not None:
            command = _load_plugin(ep)
        elif cmd_name in PLUGIN_PROVIDERS:
            command = _not_installed(cmd_name, PLUGIN_PROVIDERS[cmd_name][0])
        else:
            return None
        self.commands[cmd_name] = command
        return command

    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        """As typer's, with the plug-ins' names among the suggestions for a mistyped command."""
        if args and not args[0].startswith("-") and self.get_command(ctx, args[0]) is None:
            matches = get_close_matches(args[0], self.list_commands(ctx))
            if matches:
                ctx.fail(f"No such command {args[0]!r}. Did you mean {', '.join(repr(m) for m in matches)}?")
        return super().resolve_command(ctx, args)


app = typer.Typer(
    cls=PluginGroup,
    add_completion=False,
    no_args_is_help=True,
    help="femdem: two-scale FEM×DEM for concrete and granular materials.",
)

DISTRIBUTIONS = ("femdem-protocol", "femdem-rve", "femdem-macro", "femdem-studies")
"""The femdem distributions ``femdem --version`` reports (those installed)."""


def version_text() -> str:
    """``femdem X.Y.Z`` (this package's version, the repository's VERSION file) and, in brackets,
    every installed femdem distribution with its version."""
    installed = []
    for name in DISTRIBUTIONS:
        try:
            installed.append(f"{name} {package_version(name)}")
        except PackageNotFoundError:
            continue
    return f"femdem {__version__} ({', '.join(installed)})"


def _print_version(value: bool) -> None:
    if value:
        out.print(version_text(), highlight=False, soft_wrap=True)
        raise typer.Exit(0)


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version of femdem and exit."),
    ] = False,
) -> None:
    """femdem: two-scale FEM×DEM for concrete and granular materials."""


@app.command()
def validate(scenes: Annotated[list[Path], typer.Argument(help="Scene files (TOML).")]) -> None:
    """Validate scene files and the files they name (packing, mesh: read, element type, faces);
    exit 2 if any is invalid, naming each failing field. Scene fields a packing file overrides are
    noted on stderr."""
    bad = 0
    for path in scenes:
        try:
            s = load_scene(path)
            problems, notes = scene_checks(s, path.parent)
            if problems:
                raise SceneError(problems, source=str(path))
            for e in notes:
                err.print(f"[yellow]note[/] {path}: {e}", highlight=False, soft_wrap=True)
            out.print(f"[green]ok[/] {path} ({s.kind}, '{s.name}')", highlight=False, soft_wrap=True)
        except SceneError as exc:
            bad += 1
            for e in exc.errors:
                err.print(f"[red]invalid scene[/] {exc.source}: {e}", highlight=False, soft_wrap=True)
    if bad:
        raise typer.Exit(2)


@app.command()
def schema(
    output: Annotated[Path | None, typer.Option("--out", help="Write to this file instead of stdout.")] = None,
) -> None:
    """Print (or write) the JSON Schema of scene files."""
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
def keys(
    directory: Annotated[
        Path, typer.Option("--out", help="Directory to write the keys into (created if missing).")
    ] = Path("keys"),
    client: Annotated[
        list[str] | None, typer.Option("--client", help="Client keypair name (repeatable; default: client).")
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replace existing keypairs (every peer then needs the new files).")
    ] = False,
) -> None:
    """Generate CurveZMQ keys for the broker port: a server keypair and client keypairs (z85 certificates).

    The broker reads server.key_secret and allows every client *.key in the directory; workers read
    server.key and their own NAME.key_secret. Existing keypairs are kept unless --force.
    """
    try:
        written = generate(directory, clients=client or ["client"], force=force)
    except (CurveKeyError, OSError) as exc:
        err.print(f"[red]error:[/] --out {directory}: {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    for path in written:
        out.print(f"wrote {path}", highlight=False, soft_wrap=True)
    if not written:
        out.print(f"{directory}: the keys exist (--force replaces them)", highlight=False, soft_wrap=True)
    out.print(
        f"pass them with --keys {directory} or {ENV_DIR}={directory} (femdem serve, femdem worker)",
        highlight=False,
        soft_wrap=True,
    )


@app.command(add_help_option=False, context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def broker(ctx: typer.Context) -> None:
    """Run the standalone RVE job broker (femdem broker --help lists its options).

    The options are those of ``python -m femdem_protocol.broker`` (--frontend, --backend, --keys,
    --insecure, ...); bad ones exit 2.
    """
    broker_service.main(list(ctx.args), prog="femdem broker")


def main() -> None:
    """Console entry point."""
    app()
