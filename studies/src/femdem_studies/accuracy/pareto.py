"""The Pareto front of settings measured by (cost, error): those no other setting beats on both."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["pareto_front", "dominates"]


def dominates(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """True if ``a`` = (cost, error) is no worse than ``b`` in both and better in one."""
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


def pareto_front(costs: Sequence[float], errors: Sequence[float]) -> list[int]:
    """Indices of the non-dominated points, in increasing cost (and so decreasing error).

    Points with a non-finite cost or error are never on the front. Of exact duplicates the
    first is kept. O(n log n): sort by (cost, error), keep each point whose error is below every
    error seen before it.
    """
    if len(costs) != len(errors):
        raise ValueError(f"costs and errors differ in length ({len(costs)} != {len(errors)})")
    ok = [i for i in range(len(costs)) if math.isfinite(costs[i]) and math.isfinite(errors[i])]
    ok.sort(key=lambda i: (costs[i], errors[i], i))
    front: list[int] = []
    best = math.inf
    for i in ok:
        if errors[i] < best:
            front.append(i)
            best = errors[i]
    return front
