"""Dotted-key overrides of a scene's plain dict (``"solver.dem.fixed_steps"``, list items by index:
``"macro.displacements.2.uy"``), for studies that derive scene variants from a scene file."""

from __future__ import annotations

from typing import Any

__all__ = ["set_dotted"]


def set_dotted(data: dict, dotted: str, value: Any, *, delete_marker: Any = None) -> None:
    """Set ``data[a][b]...[z] = value`` for ``dotted = "a.b...z"`` in place, creating missing
    tables; a numeric part indexes a list. ``value is delete_marker`` (when a marker is given)
    removes the key instead. A missing list item or a part that is not a number for a list raises
    ``KeyError`` naming the dotted key."""
    node: Any = data
    *head, last = dotted.split(".")
    try:
        for key in head:
            node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
        if delete_marker is not None and value is delete_marker:
            if isinstance(node, dict):
                node.pop(last, None)
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    except (IndexError, ValueError) as exc:
        raise KeyError(f"{dotted}: no such scene entry ({exc})") from None
