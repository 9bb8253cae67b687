"""One version source (issue 19 point 6): the repository's VERSION file.

Each package's pyproject takes its version from it (setuptools dynamic version; the package's
VERSION is a link to ../VERSION), the packages' ``__version__`` from the installed metadata, and
the image tags of docker-compose.yml and deploy/k8s, which must be literals, are checked here
against it. Bumping the version is one edit of VERSION (plus the tags, which this test names).
"""
from __future__ import annotations

import ast
import re
import tomllib
from importlib.metadata import distribution
from pathlib import Path

import pytest
import yaml
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[2]
VERSION = (ROOT / "VERSION").read_text(encoding="utf-8").strip()
PACKAGES = {"protocol": ("femdem-protocol", "femdem_protocol"), "rve-worker": ("femdem-rve", "femdem_rve"),
            "macro": ("femdem-macro", "femdem_macro"), "studies": ("femdem-studies", "femdem_studies")}


def test_version_file_is_one_release_number() -> None:
    assert re.fullmatch(r"\d+\.\d+\.\d+", VERSION), VERSION
    assert (ROOT / "VERSION").read_text(encoding="utf-8") == VERSION + "\n"


def test_every_pyproject_with_a_project_table_is_one_of_the_packages() -> None:
    found = {p.parent.name for p in ROOT.glob("*/pyproject.toml") if "project" in tomllib.loads(p.read_text())}
    assert found == set(PACKAGES)


@pytest.mark.parametrize("folder", sorted(PACKAGES))
def test_package_version_comes_from_the_version_file(folder: str) -> None:
    meta = tomllib.loads((ROOT / folder / "pyproject.toml").read_text())
    assert "version" not in meta["project"] and "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"file": "VERSION"}
    link = ROOT / folder / "VERSION"
    assert link.is_symlink() and link.samefile(ROOT / "VERSION")
    dist_name, module = PACKAGES[folder]
    assert distribution(dist_name).version == VERSION  # the installed metadata (reinstall after a bump)
    for req in map(Requirement, meta["project"]["dependencies"]):
        if req.name.startswith("femdem-"):
            assert req.specifier.contains(VERSION), f"{folder}: {req} excludes {VERSION}"


@pytest.mark.parametrize("module", ["femdem_protocol", "femdem_rve", "femdem_macro"])
def test_dunder_version_is_the_metadata_version(module: str) -> None:
    assert __import__(module).__version__ == VERSION


def _images() -> list[tuple[str, str]]:
    images = [(f"docker-compose.yml:{name}", svc["image"])
              for name, svc in yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"].items()]
    for path in sorted((ROOT / "deploy" / "k8s").glob("*.yaml")):
        for doc in yaml.safe_load_all(path.read_text()):
            spec = ((doc or {}).get("spec") or {}).get("template", {}).get("spec", {})
            images += [(f"{path.name}:{c['name']}", c["image"])
                       for c in spec.get("containers", []) + spec.get("initContainers", [])]
    return [(where, image) for where, image in images if image.startswith("femdem/")]


def test_image_tags_are_the_version() -> None:
    images = _images()
    assert len(images) >= 5  # compose: keys, api, rve-worker; k8s: api, rve-worker
    wrong = [(where, image) for where, image in images if image.rsplit(":", 1)[1] != VERSION]
    assert wrong == [], f"image tags differ from VERSION {VERSION}: {wrong}"


def test_no_version_literal_in_the_packages() -> None:
    """No string constant equal to the version in the packages' source: they read ``__version__``."""
    found = []
    for folder, (_, module) in PACKAGES.items():
        for path in sorted((ROOT / folder / "src" / module).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Constant) and node.value == VERSION:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []
