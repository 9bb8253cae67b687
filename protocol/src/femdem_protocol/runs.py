"""What running a scene means to every package: the scene-runner interface, where runners are
registered, and the exception a cancelled run raises.

A *scene runner* runs one kind of pure-DEM scene end to end: it prepares the assembly, drives it
along ``scene.loading``, writes ``results.json`` (and the run's own VTU and figures) into the run
folder and returns the run's summary. Runners are plugins: a package registers one per
``loading.type`` under the entry-point group :data:`SCENE_RUNNERS` (``femdem.scene_runners``;
``femdem_rve`` registers ``biaxial``, ``strain-path`` and ``uniaxial-platen``), and the macro
runner (``femdem_macro.runner.execute``) finds them there, so it never imports the DEM package.
Two-scale scenes are run by the macro package itself.

The caller records the run (manifest, ``summary.json``); when a runner's summary names no
``figures`` and the scene asks for figures, the caller draws the standard figures of the
``results.json`` the runner wrote.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

__all__ = ["SCENE_RUNNERS", "RunCancelled", "SceneRunner", "scene_runner_name"]

#: Entry-point group of the pure-DEM scene runners, one entry point per ``loading.type``.
SCENE_RUNNERS = "femdem.scene_runners"


class RunCancelled(Exception):
    """Raised inside a run when its cancel event is set; the run stops after the current step."""


class SceneRunner(Protocol):
    """Runs one pure-DEM scene into ``out_dir`` and returns its summary (a JSON-able dict).

    Parameters
    ----------
    scene : femdem_protocol.scene.DemScene
        The validated scene.
    out_dir : Path
        The run folder (exists).
    on_event : callable or None
        Receives the run's events (``{"type": "step" | "log" | "progress", ...}``).
    cancel : threading.Event
        Set by the caller to stop the run; the runner then raises :class:`RunCancelled`.
    base_dir : Path
        Folder that relative file names of the scene (e.g. a packing file) are resolved against.
    """

    def __call__(
        self,
        scene: Any,
        out_dir: Path,
        *,
        on_event: Callable[[dict[str, Any]], None] | None,
        cancel: threading.Event,
        base_dir: Path,
    ) -> dict[str, Any]: ...


def scene_runner_name(scene: Any) -> str:
    """Name of the entry point in :data:`SCENE_RUNNERS` that runs the pure-DEM ``scene``: its
    ``loading.type`` (``"biaxial"``, ``"strain-path"`` or ``"uniaxial-platen"``)."""
    return str(scene.loading.type)
