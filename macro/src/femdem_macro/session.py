"""femdem from Python: load or build a scene, change it, run it here or on a service, read the results.

::

    import femdem_macro as fd

    scene = fd.load_scene("scenes/demo-two-scale.toml")
    scene = fd.with_changes(scene, {"material.n_grains": 40, "macro.mesh.nx": 1, "macro.mesh.ny": 1})
    res = fd.run_scene(scene, "out/demo-small")                # embedded, RVEs in this process
    res.curve                                            # pandas DataFrame, one row per step
    res.gauss.sigma[-1]                                  # (n_gp, 2, 2) Cauchy stress [Pa], last step
    res.snapshot(step=2, gp=0).x                         # (n, 2) disc centres [m]
    fd.open_run("out/demo-small")                        # the same Results, from the folder

The names, their units and shapes: ``docs/python-api.md``. Embedded runs are
:func:`femdem_macro.runner.execute`, the call ``femdem run`` makes; service runs go through the
REST API of ``femdem serve`` (:mod:`femdem_macro.rest_client`). Both compute the same bits.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from femdem_protocol.run_files import write_bytes_atomic
from femdem_protocol.scene import (
    DemScene,
    FieldError,
    Scene,
    SceneError,
    TwoScaleScene,
    parse_scene,
    scene_to_dict,
)
from femdem_protocol.scene import load_scene as _load_scene_file
from femdem_protocol.scene.dotted import set_dotted

from .rest_client import ServiceClient, ServiceError
from .run_results import Results, RunFolderError, open_run

__all__ = ["load_scene", "with_changes", "run_scene", "open_run", "Results", "ServiceError", "RunFolderError"]

SceneLike = Scene | Mapping[str, Any] | str | Path


def load_scene(scene: SceneLike) -> Scene:
    """A validated scene from a TOML file path, a plain mapping (parsed TOML or JSON), or a
    :class:`~femdem_protocol.scene.Scene` (returned as it is).

    Raises
    ------
    SceneError
        (a ValueError) naming every failing field, e.g. ``material.contact.friction_deg: must be
        in [0, 90), got 95``.
    """
    if isinstance(scene, DemScene | TwoScaleScene):
        return scene
    if isinstance(scene, str | Path):
        return _load_scene_file(scene)
    if isinstance(scene, Mapping):
        return parse_scene(dict(scene), "scene")
    raise TypeError(f"a scene is a path, a mapping or a Scene, not {type(scene).__name__}")


def with_changes(scene: SceneLike, changes: Mapping[str, Any]) -> Scene:
    """``scene`` with dotted-key ``changes`` (``{"material.seed": 2, "macro.displacements.2.uy":
    -0.001}``; a number indexes a list), validated again: a new Scene, the old one unchanged.

    Raises
    ------
    SceneError
        A key that names no scene entry, or a value the schema refuses (naming the field).
    """
    data = scene_to_dict(load_scene(scene))
    errors = []
    for key, value in changes.items():
        try:
            set_dotted(data, key, value)
        except (KeyError, TypeError, AttributeError) as exc:
            why = str(exc.args[0]) if exc.args else type(exc).__name__
            errors.append(FieldError(key, why.removeprefix(f"{key}: ")))
    if errors:
        raise SceneError(errors, "scene changes")
    return parse_scene(data, "scene with changes")


def _scene_and_path(scene: SceneLike) -> tuple[Scene, Path | None]:
    if isinstance(scene, str | Path):
        return load_scene(scene), Path(scene)
    return load_scene(scene), None


def _fresh_folder(scene: Scene, out_dir: str | Path | None, force: bool) -> Path:
    """The results folder: ``out_dir`` (refused if it holds a run, unless ``force``: then the
    earlier run's files are removed, as ``femdem run --force``), or a new ``out/<name>-<time>``."""
    from .run import RUN_FILES
    from .run_record import new_run_dir

    if out_dir is None:
        return new_run_dir(scene.name)
    out = Path(out_dir)
    if (out / "manifest.json").exists():
        if not force:
            raise FileExistsError(
                f"{out} holds a run (manifest.json): open it with open_run({str(out)!r}), choose "
                "another out_dir, or pass force=True to replace it"
            )
        for name in RUN_FILES:
            path = out / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists() or path.is_symlink():
                path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out


def run_scene(
    scene: SceneLike,
    out_dir: str | Path | None = None,
    *,
    workers: int = 0,
    force: bool = False,
    store_url: str = "",
    on_event: Callable[[dict[str, Any]], None] | None = None,
    service_url: str | None = None,
    token: str | None = None,
    service_data: str | Path | None = None,
    timeout_s: float | None = None,
    poll_s: float = 0.5,
) -> Results:
    """Run ``scene`` and return its :class:`~femdem_macro.run_results.Results`.

    Embedded (no ``service_url``): :func:`femdem_macro.runner.execute` into ``out_dir`` (default:
    a new ``out/<name>-<time>`` folder), after the checks ``femdem run`` makes (packing and mesh
    files read and compared with the scene). A scene given as a path resolves the files it names
    against the file's folder, a Scene or mapping against the current directory.

    On a service (``service_url``, e.g. ``http://127.0.0.1:8000``; ``token`` its bearer token):
    the scene is submitted to ``POST /v1/runs`` and followed until it ends (``timeout_s``, polled
    every ``poll_s`` [s]). Then, in this order:

    * with ``service_data`` (the service's ``--data`` folder, readable here) the run's own folder
      is opened, as for an embedded run (snapshots included);
    * else, where the service serves run files (``GET /v1/runs/{id}/files/...``), its
      ``manifest.json``, ``results.json``, ``summary.json`` (``progress.json``) are downloaded into
      ``out_dir`` (default a new ``out/<name>-<time>``) and opened there: everything but the
      snapshots, which stay in the service's store (readable only where that store is);
    * else the Results hold what the REST API serves: the curve (from step 1), the Newton
      iterations and increment per step, the Gauss-point F, P and σ, the summary (no residuals,
      no Gauss-point coordinates, no snapshots; ``folder`` is None).

    Parameters
    ----------
    workers : int
        Embedded only: 0 = RVEs in this process (default), N > 0 = N local worker processes,
        -1 = one per core. The answers are the same bits for every choice.
    force : bool
        Embedded only: replace an earlier run in ``out_dir`` (else FileExistsError).
    store_url : str
        Embedded only: the snapshot store (default ``local:<out_dir>/store``).
    on_event : callable
        Embedded only: receives every run event (``{"type": "step", ...}``, ``"log"``, ``"state"``).

    Raises
    ------
    SceneError
        (a ValueError) for an invalid scene, naming the field; nothing is written.
    RunCancelled, Exception
        What the embedded run raised (its folder then says 'failed' or 'cancelled' and opens
        with :func:`open_run`, with the steps converged so far).
    ServiceError
        The service refused the request or the run failed there.
    """
    s, scene_path = _scene_and_path(scene)
    if service_url is not None:
        return _run_on_service(s, service_url, token, service_data, out_dir, timeout_s, poll_s)
    from .preflight import preflight
    from .runner import execute

    base_dir = scene_path.parent if scene_path is not None else Path(".")
    problems = preflight(s, base_dir)
    if problems:
        raise SceneError(problems, str(scene_path or "scene"))
    out = _fresh_folder(s, out_dir, force)
    execute(s, out, workers=workers, store_url=store_url, on_event=on_event, scene_path=scene_path)
    return open_run(out)


def _run_on_service(
    scene: Scene,
    url: str,
    token: str | None,
    service_data: str | Path | None,
    out_dir: str | Path | None,
    timeout_s: float | None,
    poll_s: float,
) -> Results:
    client = ServiceClient(url, token=token)
    run_id = str(client.submit(scene_to_dict(scene))["id"])
    info = client.wait(run_id, timeout_s=timeout_s, poll_s=poll_s)
    if info.get("state") == "failed":
        raise ServiceError(f"run {run_id} failed on {url}: {info.get('error')}")
    if service_data is not None:
        folder = Path(service_data) / "runs" / run_id
        if (folder / "manifest.json").exists():
            return open_run(folder)
    downloaded = _download_run(client, run_id, scene, out_dir)
    if downloaded is not None:
        return downloaded
    return _rest_results(client, run_id, info, scene)


#: the files of a run folder that :func:`open_run` reads
_RUN_RECORDS = ("manifest.json", "summary.json", "results.json", "progress.json")


def _download_run(client: ServiceClient, run_id: str, scene: Scene, out_dir: str | Path | None) -> Results | None:
    """The service run's record files downloaded into ``out_dir`` (default a new
    ``out/<name>-<time>``) and opened there; None when the service serves no run files."""
    from .run_record import new_run_dir

    blobs = {name: client.download(run_id, name) for name in _RUN_RECORDS}
    if blobs["manifest.json"] is None or (blobs["results.json"] is None and blobs["progress.json"] is None):
        return None
    out = Path(out_dir) if out_dir is not None else new_run_dir(scene.name)
    if (out / "manifest.json").exists():
        raise FileExistsError(f"{out} holds a run (manifest.json): choose another out_dir for the download")
    out.mkdir(parents=True, exist_ok=True)
    for name, data in blobs.items():
        if data is not None:
            write_bytes_atomic(out / name, data)
    return open_run(out)


def _rest_results(client: ServiceClient, run_id: str, info: Mapping[str, Any], scene: Scene) -> Results:
    """Results from what the REST API serves (see :func:`run_scene`)."""
    points = client.curve(run_id)
    curve_keys = ("step", "load_factor", "axial_strain", "volumetric_strain", "deviatoric_stress")
    curve = {k: [p.get(k) for p in points] for k in curve_keys}
    steps: list[dict[str, Any]] = []
    with_fields = set(client.field_steps(run_id)) if scene.kind == "two-scale" else set()
    for p in points:
        rec: dict[str, Any] = {
            "step": p["step"],
            "t": p.get("load_factor"),
            "increment": p.get("dt"),
            "newton_iterations": p.get("newton_iterations"),
        }
        if p["step"] in with_fields:
            rec["gauss"] = client.fields(run_id, int(p["step"]))
        steps.append(rec)
    doc = {"kind": scene.kind, "name": scene.name, "curve": curve, "steps": steps if scene.kind == "two-scale" else []}
    summary = dict(info.get("summary") or {})
    return Results(
        doc,
        folder=None,
        status=str(info.get("state")),
        kind=scene.kind,
        scene=scene,
        summary=summary,
        manifest={"service_url": client.url, "run_id": run_id},
    )
