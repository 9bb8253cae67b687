"""``/v1/runs/{id}/curve`` and ``/fields``: results as JSON or CSV, read from storage per request."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import StreamingResponse

from ..deps import StoreDep
from ..responses import MAX_SEQ, refusals
from ..run_views import ResultsUnavailable, curve_csv, curve_points, gauss_fields, gauss_fields_csv, read_results
from ..schemas import CurvePublic

__all__ = ["router"]

router = APIRouter()

RunId = Annotated[str, Path(min_length=1, max_length=64)]
Format = Annotated[Literal["json", "csv"], Query(description="json (default) or csv")]


@router.get(
    "/{run_id}/curve",
    response_model=CurvePublic,
    responses={
        200: {"content": {"text/csv": {"schema": {"type": "string"}}}, "description": "The curve (JSON, or CSV)."},
        **refusals(404),
    },
)
def get_curve(run_id: RunId, store: StoreDep, format: Format = "json") -> CurvePublic | StreamingResponse:
    """Deviatoric stress (Pa), axial and volumetric strain, load factor and iterations of every converged step."""
    run = store.get(run_id)
    points = curve_points(store.step_events(run.id))
    if format == "csv":
        return StreamingResponse(
            curve_csv(points),
            media_type="text/csv; charset=utf-8",
            headers={"Content-Disposition": f'attachment; filename="{run.id}-curve.csv"'},
        )
    return CurvePublic(run_id=run.id, points=points)


@router.get("/{run_id}/fields", responses=refusals(404))
def list_fields(run_id: RunId, store: StoreDep) -> dict:
    """Steps with Gauss-point fields in the run's ``results.json`` and the field names."""
    try:
        steps = read_results(store.get(run_id).out_dir)["steps"]
    except ResultsUnavailable as exc:
        raise HTTPException(404, str(exc)) from None
    with_fields = [s for s in steps if isinstance(s, dict) and isinstance(s.get("gauss"), dict)]
    names = sorted({name for s in with_fields for name in s["gauss"]})
    return {"run_id": run_id, "steps": [s.get("step") for s in with_fields], "fields": names}


@router.get(
    "/{run_id}/fields/{step}",
    response_model=None,
    responses={
        200: {
            "content": {"application/json": {"schema": {"type": "object"}}, "text/csv": {"schema": {"type": "string"}}},
            "description": "The step's fields (JSON, or CSV).",
        },
        **refusals(404),
    },
)
def get_fields(
    run_id: RunId, step: Annotated[int, Path(ge=0, le=MAX_SEQ)], store: StoreDep, format: Format = "json"
) -> dict | StreamingResponse:
    """The Gauss-point fields (``P``, ``sigma``, ``F``, ... per Gauss point) of one converged step."""
    try:
        fields = gauss_fields(store.get(run_id).out_dir, step)
    except ResultsUnavailable as exc:
        raise HTTPException(404, str(exc)) from None
    if format == "csv":
        return StreamingResponse(gauss_fields_csv(fields), media_type="text/csv; charset=utf-8")
    return {"run_id": run_id, "step": step, "fields": fields}
