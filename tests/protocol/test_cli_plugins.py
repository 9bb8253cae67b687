"""The ``femdem`` command's plug-ins (issue 19 point 5): sub-commands that other packages register
in the entry-point group ``femdem.commands``, so that ``femdem_protocol`` imports none of them.

Fake entry points (a module written to ``tmp_path``) stand in for the packages where a case needs
a plug-in that no package provides; the installed ones are checked against the shared contract.
"""
from __future__ import annotations

import ast
import sys
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

import pytest
from typer.testing import CliRunner

from femdem_protocol import cli

PLUGIN = '''
import typer

hello_app = typer.Typer(no_args_is_help=True, help="Greetings.")


@hello_app.command("greet")
def greet(name: str = "world") -> None:
    """Greet someone."""
    print(f"hello {name}")


def shout(word: str) -> None:
    """Print WORD in capitals and exit 3."""
    print(word.upper())
    raise typer.Exit(3)
'''

BROKEN = "import femdem_no_such_dependency_xyz\n\ndef cmd() -> None:\n    pass\n"


@pytest.fixture()
def fake_plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[EntryPoint]:
    (tmp_path / "femdem_fake_plugin.py").write_text(PLUGIN)
    (tmp_path / "femdem_fake_broken.py").write_text(BROKEN)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("femdem_fake_plugin", "femdem_fake_broken"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    eps = [EntryPoint("hello", "femdem_fake_plugin:hello_app", cli.COMMANDS_GROUP),
           EntryPoint("shout", "femdem_fake_plugin:shout", cli.COMMANDS_GROUP),
           EntryPoint("broken", "femdem_fake_broken:cmd", cli.COMMANDS_GROUP),
           EntryPoint("run", "femdem_no_such_package.cli:run", cli.COMMANDS_GROUP)]  # metadata without files
    monkeypatch.setattr(cli, "entry_points", lambda group: eps if group == cli.COMMANDS_GROUP else [])
    return eps


def invoke(*args: str):
    return CliRunner().invoke(cli.app, list(args))


def test_a_typer_group_and_a_function_become_sub_commands(fake_plugins) -> None:
    done = invoke("hello", "greet", "--name", "Ann")
    assert (done.exit_code, done.output) == (0, "hello Ann\n")
    done = invoke("shout", "hi")
    assert (done.exit_code, done.output) == (3, "HI\n")
    assert invoke("hello").exit_code == 2  # the group's own settings (no_args_is_help) are kept


def test_a_known_command_whose_package_is_missing_exits_2_naming_it(fake_plugins) -> None:
    for args, package, folder in ((["run", "scene.toml", "--out", "o"], "femdem-macro", "./macro"),
                                  (["worker", "--broker", "tcp://h:5555"], "femdem-rve", "./rve-worker"),
                                  (["bench", "dem", "--quick"], "femdem-studies", "./studies")):
        done = invoke(*args)
        assert done.exit_code == 2, done.output
        text = " ".join(done.output.split())
        assert f"needs the '{package}' package, which is not installed (pip install {folder})" in text, text


def test_a_mistyped_command_suggests_plug_ins_too(fake_plugins) -> None:
    done = invoke("shuot", "hi")
    assert done.exit_code == 2
    assert "Did you mean 'shout'?" in done.output
    assert "femdem_fake_plugin" not in sys.modules  # suggesting loads nothing


def test_an_import_error_inside_a_plugin_is_not_hidden(fake_plugins) -> None:
    done = invoke("broken")
    assert isinstance(done.exception, ModuleNotFoundError)
    assert done.exception.name == "femdem_no_such_dependency_xyz"


def test_plugins_load_only_when_their_command_runs(fake_plugins, tmp_path: Path) -> None:
    scene = Path(__file__).resolve().parents[2] / "scenes" / "biaxial-dem.toml"
    assert invoke("validate", str(scene)).exit_code == 0
    assert invoke("schema", "--out", str(tmp_path / "s.json")).exit_code == 0
    assert "femdem_fake_plugin" not in sys.modules and "femdem_fake_broken" not in sys.modules
    help_text = invoke("--help").output
    for name in ("validate", "schema", "keys", "broker", "hello", "shout", "run", "worker", "bench", "reproduce"):
        assert f" {name} " in help_text, name
    flat = " ".join(help_text.split())
    assert "not installed: needs the 'femdem-rve'" in flat
    assert "cannot be loaded: ModuleNotFoundError" in flat  # a broken plug-in breaks no other command's help


def test_installed_plugins_follow_the_contract() -> None:
    """run, serve, plot from femdem-macro; worker from femdem-rve; bench, reproduce (if installed)
    from femdem-studies; the protocol's own commands are not plug-ins."""
    eps = {ep.name: ep for ep in entry_points(group=cli.COMMANDS_GROUP)}
    assert {"run", "serve", "plot", "worker"} <= set(eps)
    assert not {"validate", "schema", "keys", "broker"} & set(eps)
    for name, ep in eps.items():
        if name in cli.PLUGIN_PROVIDERS:
            assert ep.dist is not None and ep.dist.name == cli.PLUGIN_PROVIDERS[name][0], (name, ep)
    assert {eps[n].value for n in ("run", "serve", "plot")} == {"femdem_macro.cli:run", "femdem_macro.cli:serve",
                                                                 "femdem_macro.cli:plot"}
    assert eps["worker"].value == "femdem_rve.cli:worker"


@pytest.mark.parametrize("command, options", [
    ("run", ["--out", "--workers", "--store", "--broker"]),
    ("serve", ["--host", "--port", "--data", "--workers", "--store", "--broker", "--keys", "--insecure"]),
    ("plot", []),
    ("worker", ["--broker", "--store", "--threads", "--name", "--health-file", "--keys", "--key-name", "--insecure"]),
])
def test_moved_commands_keep_their_options(command: str, options: list[str]) -> None:
    done = invoke(command, "--help")
    assert done.exit_code == 0, done.output
    for option in options:
        assert option in done.output, (command, option)


_IMPORTERS = {"import_module", "__import__", "find_spec", "import_string", "load_module"}
# the dependency rule of .importlinter: package -> the packages it must not import
_FORBIDDEN = {"femdem_protocol": ("femdem_macro", "femdem_rve", "femdem_studies"),
              "femdem_macro": ("femdem_rve", "femdem_studies"),
              "femdem_rve": ("femdem_macro", "femdem_studies")}


@pytest.mark.parametrize("package", sorted(_FORBIDDEN))
def test_no_package_names_a_forbidden_one_in_an_import(package: str) -> None:
    """No ``import`` statement (at any depth) and no importlib call with a literal module name in
    ``package`` reaches a package the rule forbids it (import-linter checks the statements; this
    also catches ``importlib.import_module("femdem_macro...")``, as the old CLI did)."""
    root = Path(__import__(package).__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.Call):
                func = node.func
                fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
                if fname in _IMPORTERS:
                    names = [a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            found += [f"{path.relative_to(root)}:{node.lineno} {n}" for n in names
                      if n.split(".")[0] in _FORBIDDEN[package]]
    assert found == []
