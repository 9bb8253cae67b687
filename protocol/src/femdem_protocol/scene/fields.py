"""Shared building blocks of the scene schema: strict base model and range-checked numbers.

Every scene model forbids unknown keys (a typo is an error, not a silent default), refuses
NaN and infinities, and reports a range violation as ``must be in [lo, hi), got v`` so that the
CLI and the REST API can name the field and the reason in one line.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field
from pydantic.fields import FieldInfo

__all__ = ["SceneModel", "Real", "PositiveInt", "interval"]


class SceneModel(BaseModel):
    """Base of every scene section: frozen, strict about unknown keys, finite numbers only."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True)


def _bracket(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def interval(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    description: str = "",
) -> FieldInfo:
    """The field of a float restricted to an interval, with a readable error and JSON-Schema bounds.

    Parameters
    ----------
    lo, hi : float or None
        Bounds; ``None`` means unbounded on that side.
    lo_open, hi_open : bool
        Whether the bound itself is excluded.
    description : str
        Shown in the JSON Schema; must name the unit.

    Returns
    -------
    FieldInfo
        The field of ``Annotated[float, AfterValidator(check), Field(...)]``, to be used as the
        metadata of an ``Annotated`` float (a type checker accepts a call there, not in the type):
        ``friction_deg: Annotated[float, interval(0, 90, hi_open=True, description="... [deg]")] = 30.0``.
    """
    text = _bracket(lo, hi, lo_open, hi_open)

    def check(v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"must be a finite number, got {v}")
        bad = (lo is not None and (v < lo or (lo_open and v == lo))) or (
            hi is not None and (v > hi or (hi_open and v == hi))
        )
        if bad:
            raise ValueError(f"must be in {text}, got {v:g}")
        return float(v)

    extra: dict[str, Any] = {}
    if lo is not None:
        extra["exclusiveMinimum" if lo_open else "minimum"] = lo
    if hi is not None:
        extra["exclusiveMaximum" if hi_open else "maximum"] = hi
    # the form as a runtime value (FieldInfo.from_annotation is typed for classes only)
    annotated: Any = Annotated[float, AfterValidator(check), Field(description=description, json_schema_extra=extra)]
    return FieldInfo.from_annotation(annotated)


Real = float


def _positive_int(v: int) -> int:
    if v < 1:
        raise ValueError(f"must be a positive integer, got {v}")
    return v


PositiveInt = Annotated[int, AfterValidator(_positive_int), Field(json_schema_extra={"minimum": 1})]
