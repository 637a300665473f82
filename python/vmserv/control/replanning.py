"""Replanning when the world has changed since the memory was taken (docs/conditions.md).

When the closed loop (:func:`vmserv.control.servo.run_servo`) would stop short of the goal, or
has lost its path, a :class:`Replanner` locates the current image in the memory again, drops the
edges that failed, plans again from the current image to the same desired image (Dijkstra
without the dropped edges) and gives the loop a new controller on the new path, which goes on
from the robot's current pose. At most ``max_replans`` times.

What triggers a replan (the *reason* recorded):

- ``STALLED``: the controller's own stall test (no progress for ``stall_time`` seconds);
- a held status (``FEATURES_LOST``, ``GEOMETRY_FAILED``, ...) kept for more steps than the
  loop's holding limit, where the loop would otherwise stop;
- ``PATH_LOST``: for :data:`LOST_TIME_S` seconds on end, more of the path's points that the
  controller's geometry places in the free area are not found there (the guided matching finds
  no patch like theirs: ``num_rejected``) than are tracked, and at least
  :data:`MISSING_MIN_PREDICTED` of them: the world is not what the memory holds (a path image's
  photograph taken away, an occluder that stays in the way). A person walking through the view
  of the shipped ``walker`` presets kept that up for at most 47 steps (1.9 s) in the 63 runs of
  the conditions benchmark, but once, standing in the mobile base's goal view, for 3 s.

What is dropped, at each replan. The current image is located in the memory first (the base
images it matches robustly now, in the changed world: *verified*); then the *missing* images
are those the run's geometry places in the current view and the view does not show:

- a path image ahead (from the attracted set's image psi_a on, the desired image excepted) of
  which the controller's current geometry places at least :data:`MISSING_MIN_PREDICTED` points
  in the free area, of which it tracks at most a share :data:`MISSING_MAX_FOUND`, and which the
  current image does not match robustly either;
- a graph neighbour B of a verified base image V, of which the homographies current-V (the
  location's) and V-B (the memory's edge) place at least :data:`MEMORY_MIN_PREDICTED` points
  in the current frame, and which the current image does not match robustly (fewer verified
  matches than the memory's ``min_matches``); homography edges only.

Each missing image leaves the graph: every one of its edges in the memory's graph is dropped,
and its joins to the query images (``(initial, image)``, ``(image, desired)``). The desired
image is never judged missing: it is the goal, without it no path is left (a person standing in
the goal view hides its points; the run may still get there). When no image is missing (a
stall or a hold without that evidence), the path edge from psi_a to psi_{a+1} is dropped, a
being the last attracted set of the controller (clamped to [0, N - 1]). The dropped edges stay
dropped for the rest of the run.

Each plan names its initial image ``initial`` (the current image at that replan) and its
desired image ``desired``: an edge dropped with one of those names applies to the query images
of the later plans.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vmserv.memory.image_path import ImagePath
from vmserv.memory.matching import match_features, pair_seed
from vmserv.memory.planning import plan_path
from vmserv.memory.visual_memory import Location, VisualMemory
from vmserv.schema import check_int, check_number

__all__ = [
    "DEFAULT_MAX_REPLANS",
    "LOST_TIME_S",
    "MEMORY_MIN_PREDICTED",
    "MISSING_MAX_FOUND",
    "MISSING_MIN_PREDICTED",
    "PATH_LOST",
    "ReplanEvent",
    "Replanner",
]

_log = logging.getLogger(__name__)

#: replans a run may make unless told otherwise (``--max-replans``)
DEFAULT_MAX_REPLANS = 3
#: seconds on end of more points predicted in the view and not found than tracked: the path is
#: lost
LOST_TIME_S = 3.0
#: points of a path image predicted in the free area, at least, to judge it (and to count a step
#: as one of a lost path)
MISSING_MIN_PREDICTED = 20
#: share of them found, at most, for the image to be missing
MISSING_MAX_FOUND = 0.1
#: points of a memory image that the memory's homographies place in the current frame, at
#: least, to judge it by matching (:meth:`Replanner.unmatched_neighbours`)
MEMORY_MIN_PREDICTED = 60
#: the reason of a replan triggered by the lost-path test
PATH_LOST = "PATH_LOST"
#: the names of every plan's query images
INITIAL, DESIRED = "initial", "desired"


def _edge(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


@dataclass
class ReplanEvent:
    """One replan: when (the loop's step), why, what was found missing and dropped, and the new
    path (or why none was made)."""

    step: int
    reason: str
    attracted: int
    missing: list[str]
    dropped_edges: list[tuple[str, str]]
    located: list[str] = field(default_factory=list)
    path_images: list[str] = field(default_factory=list)
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    def to_dict(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "reason": self.reason,
            "ok": self.ok,
            "attracted": self.attracted,
            "missing_images": list(self.missing),
            "dropped_edges": [list(e) for e in self.dropped_edges],
            "located": list(self.located),
            "path_images": list(self.path_images),
            **({"error": self.error} if self.error is not None else {}),
        }


class Replanner:
    """Plans again from the current image when the loop stops short or loses its path.

    Parameters
    ----------
    memory : str or Path
        The memory's folder (the first path's): opened for each replan.
    desired_image : ndarray
        The desired image of the run (every replan goes to it).
    make_controller : callable
        ImagePath -> a new controller (the run's parameters).
    path : ImagePath
        The first path (its query images named ``initial`` and ``desired``).
    max_replans : int
        Replans allowed (attempts, whether they find a path or not); 0: never.
    lost_time : float
        Seconds of :data:`PATH_LOST` evidence on end before a replan.
    dt : float
        The loop's period (s): ``lost_time`` in steps.
    """

    def __init__(
        self,
        memory: str | Path,
        desired_image: np.ndarray,
        make_controller: Callable[[ImagePath], Any],
        path: ImagePath,
        *,
        max_replans: int = DEFAULT_MAX_REPLANS,
        lost_time: float = LOST_TIME_S,
        dt: float = 0.04,
    ) -> None:
        check_int(max_replans, "max_replans", 0)
        check_number(lost_time, "lost_time", 0.0, above=True)
        check_number(dt, "dt", 0.0, above=True)
        if path.names[0] != INITIAL or path.names[-1] != DESIRED:
            raise ValueError(
                f"replanning: the path's query images must be named {INITIAL!r} and "
                f"{DESIRED!r}, got {path.names[0]!r} and {path.names[-1]!r}"
            )
        self.memory_folder = Path(memory)
        self.memory: VisualMemory | None = None  # open during a replan
        self.desired_image = desired_image
        self.make_controller = make_controller
        self.max_replans = int(max_replans)
        self.lost_steps = max(1, int(round(lost_time / dt)))
        self.path = path
        self.paths: list[ImagePath] = [path]
        self.events: list[ReplanEvent] = []
        self.dropped: list[tuple[str, str]] = []
        self._last_attracted = -1

    # ----------------------------------------------------------------- what the loop asks

    @property
    def can_replan(self) -> bool:
        """Whether an attempt is left."""
        return len(self.events) < self.max_replans

    @property
    def replans(self) -> int:
        """Replans that gave a new path."""
        return sum(e.ok for e in self.events)

    def observe(self, result: dict) -> bool:
        """Note a step's result; whether it is a step of a lost path (more points predicted in
        the free area and not found than tracked, at least :data:`MISSING_MIN_PREDICTED`)."""
        if int(result["attracted"]) >= 0:
            self._last_attracted = int(result["attracted"])
        rejected = int(result["num_rejected"])
        return rejected >= MISSING_MIN_PREDICTED and rejected > int(result["num_tracked"])

    def replan(
        self, step: int, image: np.ndarray, controller: Any, result: dict, reason: str
    ) -> Any | None:
        """Drop the edges that failed, plan from ``image`` (the current frame) and return the new
        controller; None when no path was found (the event records why)."""
        if not self.can_replan:
            raise RuntimeError("replanning: no replan left")
        with VisualMemory.open(self.memory_folder) as memory:
            self.memory = memory
            try:
                return self._replan(step, image, controller, result, reason)
            finally:
                self.memory = None

    def _replan(
        self, step: int, image: np.ndarray, controller: Any, result: dict, reason: str
    ) -> Any | None:
        assert self.memory is not None
        path = self.path
        a = min(max(self._last_attracted, 0), path.num_images - 2)
        location = self.memory.locate(image, seed_name=INITIAL)
        missing = [
            n for n in self.missing_images(controller, result, a) if n not in location.verified
        ]
        missing += [n for n in self.unmatched_neighbours(location) if n not in missing]
        if missing:
            new = self._edges_of(missing)
        else:
            new = [_edge(path.names[a], path.names[a + 1])]
        new = [e for e in dict.fromkeys(new) if e not in set(self.dropped)]
        self.dropped.extend(new)
        event = ReplanEvent(step, reason, a, missing, new, located=sorted(location.verified))
        self.events.append(event)
        try:
            new_path = plan_path(
                self.memory, image, self.desired_image, excluded_edges=list(self.dropped)
            )
            ctl = self.make_controller(new_path)
        except ValueError as exc:  # not located, no path left, an unusable path
            event.error = str(exc)
            _log.warning("replan at step %d (%s): no new path: %s", step, reason, exc)
            return None
        event.path_images = list(new_path.names)
        _log.info(
            "replan at step %d (%s): missing %s, dropped %d edges; new path %s",
            step, reason, missing or "none", len(new), " -> ".join(new_path.names),
        )  # fmt: skip
        self.path = new_path
        self.paths.append(new_path)
        self._last_attracted = -1
        return ctl

    # ----------------------------------------------------------------- the evidence

    def missing_images(self, controller: Any, result: dict, first: int) -> list[str]:
        """The path images from ``first`` on, the desired image excepted, that the controller
        places in its free area (at least :data:`MISSING_MIN_PREDICTED` points) and does not
        find there (at most :data:`MISSING_MAX_FOUND` of them tracked), by name."""
        visible = list(result.get("visible_per_image") or [])
        path = self.path
        if len(visible) != path.num_images:
            return []
        u0, v0, u1, v1 = controller.free_area
        out = []
        for i in range(max(first, 1), path.num_images - 1):  # never the desired image
            p = np.asarray(controller.reprojected(i), dtype=float).reshape(-1, 2)
            inside = int(np.count_nonzero((p[:, 0] >= u0) & (p[:, 0] <= u1) & (p[:, 1] >= v0)
                                          & (p[:, 1] <= v1)))  # fmt: skip
            if inside >= MISSING_MIN_PREDICTED and visible[i] <= MISSING_MAX_FOUND * inside:
                out.append(path.names[i])
        return out

    def unmatched_neighbours(self, location: Location) -> list[str]:
        """The memory's images the current image should see and does not match: the graph
        neighbours B of the base images the current image is located at (V, verified), of
        which the homographies current-V and V-B place at least :data:`MEMORY_MIN_PREDICTED`
        points in the current frame, and which the current image does not match robustly
        (fewer verified matches than the memory's ``min_matches``), by name. Homography edges
        only (a fundamental matrix places no point)."""
        memory = self.memory
        assert memory is not None
        settings = memory.match_settings
        w, h = int(memory.camera["width"]), int(memory.camera["height"])
        dropped = {n for e in self.dropped for n in e}
        predicted: dict[str, int] = {}
        for v, located in location.verified.items():
            if located.G is None or located.model != "homography":
                continue
            for b in memory.graph.neighbors(v):
                if b in location.verified or b in dropped:
                    continue
                pair = memory.pair(v, b)
                if pair is None or pair.G is None or pair.model != "homography":
                    continue
                H = located.G @ pair.G
                if abs(H[2, 2]) < 1e-12:
                    continue
                H = H / H[2, 2]  # its sign: in front of the camera where w > 0
                q = np.asarray(memory.features(b).points, dtype=float)
                q = np.c_[q, np.ones(len(q))] @ H.T
                with np.errstate(divide="ignore", invalid="ignore"):
                    u, vv = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]
                inside = int(np.count_nonzero((q[:, 2] > 0) & (u >= 0) & (u < w) & (vv >= 0)
                                              & (vv < h)))  # fmt: skip
                predicted[b] = max(predicted.get(b, 0), inside)
        _log.debug("replan: neighbours' points predicted in the frame: %s", predicted)
        out = []
        for b in sorted(predicted):
            if predicted[b] < MEMORY_MIN_PREDICTED:
                continue
            pm = match_features(
                location.features, memory.features(b), settings, seed=pair_seed(INITIAL, b),
                fundamental=False,
            )  # fmt: skip
            if not pm.is_edge(settings.min_matches):
                out.append(b)
        return out

    def _edges_of(self, names: list[str]) -> list[tuple[str, str]]:
        """Every edge of these base images: in the memory's graph, and their joins to the
        query images."""
        assert self.memory is not None
        graph = self.memory.graph
        out: list[tuple[str, str]] = []
        for n in names:
            if n in graph:
                out.extend(sorted(_edge(n, m) for m in graph.neighbors(n)))
            out.extend((_edge(INITIAL, n), _edge(n, DESIRED)))
        return out

    def summary(self) -> dict[str, Any]:
        """What the run's summary holds of the replans."""
        return {
            "max_replans": self.max_replans,
            "replans": self.replans,
            "dropped_edges": [list(e) for e in self.dropped],
            "replanning": [e.to_dict() for e in self.events],
        }
