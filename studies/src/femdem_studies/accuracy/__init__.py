"""The accuracy-against-cost study (``femdem bench accuracy``): error metrics of a stress-strain
curve against a reference, the Pareto front of (cost, error), the study plan (which knob takes
which values) and the generated table of ``docs/accuracy.md``."""

from .metrics import curve_errors, curve_features, dilatancy_angle_deg, l2_relative
from .pareto import pareto_front

__all__ = ["curve_errors", "curve_features", "dilatancy_angle_deg", "l2_relative", "pareto_front"]
