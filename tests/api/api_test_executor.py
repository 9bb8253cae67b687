"""A slow stand-in for ``femdem_macro.runner.execute``: tests the API layer without FE or DEM.

It emits one ``step`` event per ``delay_s`` along a closed-form curve q = E ε / (1 + 50 ε), keeps
a checkpoint (the last step) in ``out_dir/checkpoint.json`` so ``resume=True`` continues from it,
and writes ``out_dir/results.json`` with Gauss-point fields like the real driver.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["SlowExecutor", "E_PA", "axial_strain", "deviatoric_stress"]

E_PA = 5.0e7


def axial_strain(step: int) -> float:
    """ε of step ``step`` (step 0 is the unloaded state)."""
    return 1.0e-3 * step


def deviatoric_stress(step: int) -> float:
    """q of step ``step``, Pa: a saturating closed form."""
    e = axial_strain(step)
    return E_PA * e / (1.0 + 50.0 * e)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


class SlowExecutor:
    """Callable with the executor contract; records its calls (``calls``) for assertions.

    Parameters
    ----------
    steps : number of load steps (λ = k / steps)
    delay_s : sleep per step, s
    fail_at : raise ``RuntimeError`` at this step (None: never)
    """

    def __init__(self, steps: int = 20, delay_s: float = 0.05, fail_at: int | None = None):
        self.steps = steps
        self.delay_s = delay_s
        self.fail_at = fail_at
        self.calls: list[dict[str, Any]] = []

    def __call__(self, scene: Any, out_dir: Path, *, on_event, cancel: threading.Event, resume: bool = False,
                 workers: int, store_url: str, broker_url: str) -> dict[str, Any]:
        self.calls.append({"scene": scene, "out_dir": out_dir, "resume": resume, "workers": workers,
                           "store_url": store_url, "broker_url": broker_url})
        checkpoint = out_dir / "checkpoint.json"
        start = json.loads(checkpoint.read_text())["step"] + 1 if resume and checkpoint.exists() else 1
        on_event({"type": "log", "message": f"{'resuming' if resume else 'starting'} at step {start}"})
        t0 = time.monotonic()
        records = []
        for k in range(start, self.steps + 1):
            if cancel.wait(self.delay_s):
                return {"steps": k - 1, "cancelled": True}
            if self.fail_at == k:
                raise RuntimeError(f"Newton did not converge at step {k}")
            e, q = axial_strain(k), deviatoric_stress(k)
            on_event({"type": "step", "step": k, "load_factor": k / self.steps, "axial_strain": e,
                      "deviatoric_stress": q, "volumetric_strain": -0.3 * e, "newton_iterations": 3,
                      "dt": 1.0 / self.steps, "wall_time_s": time.monotonic() - t0,
                      "cost": {"dem_s": 0.03, "transport_s": 0.01, "store_s": 0.004, "fe_s": 0.005, "idle_s": 0.001}})
            records.append({"step": k, "t": k / self.steps,
                            "gauss": {"P": [[[q, 0.0], [0.0, -q]]] * 4, "det_q_min": [1.0, 0.9, 0.8, 0.7]}})
            _write_json(checkpoint, {"step": k})
            _write_json(out_dir / "results.json", {"steps": records})
        return {"steps": self.steps, "completed": True}
