"""The settings of the study of ``vmserv reproduce``, the same for every scene and method."""

from __future__ import annotations

__all__ = ["DEFAULT_SEEDS", "DT", "MAX_STEPS", "METHODS", "METHOD_LABELS"]

#: the seeds of the random scenes of ``vmserv reproduce``
DEFAULT_SEEDS: tuple[int, ...] = (1, 2, 3, 4, 5)
#: the methods compared, in the order of the table
METHODS: tuple[str, ...] = ("proposed", "interpolation", "switching")
METHOD_LABELS = {
    "proposed": "proposed",
    "interpolation": "(a) interpolation + IBVS",
    "switching": "(b) switching IBVS",
}
#: control period of every run [s]
DT = 0.04
#: cap on the steps of a run (120 s of motion); a run stopped there is recorded as MAX_STEPS
MAX_STEPS = 3000
