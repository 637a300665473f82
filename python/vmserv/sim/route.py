"""A route to teach: the waypoints a person drives a mobile base along, its speed, the camera's
height; and the distance of a path from a route (the repeat's lateral deviation).

A route file (YAML)::

    speed: 0.5                 # m/s while teaching
    height: 0.3                # the camera's height above the floor (m)
    waypoints:                 # x, y in metres on the floor, in order; the heading follows them
      - [0.0, 0.0]
      - [8.0, 0.0]

The camera looks ahead, horizontal, along the route's heading (the start pose of
:meth:`Route.start_pose`); the base is under it (``vmserv.robots.mobile_base``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator

from vmserv.schema import Model, check_number, float_list, validate
from vmserv.yaml_files import load_yaml

__all__ = ["MAX_WAYPOINTS", "Route", "distance_to_polyline", "forward_camera_pose"]

MAX_WAYPOINTS = 10_000
MAX_COORDINATE_M = 10_000.0
MAX_SPEED = 2.0  # m/s: a person walking a base, fast


def _speed(value: Any) -> float:
    return check_number(value, "", 0.0, MAX_SPEED, above=True)


def _height(value: Any) -> float:
    return check_number(value, "", 0.0, 10.0, above=True)


def _waypoints(value: Any) -> Any:
    if not isinstance(value, list) or not 2 <= len(value) <= MAX_WAYPOINTS:
        n = len(value) if isinstance(value, list) else None
        raise ValueError(
            f"expected a list of 2 to {MAX_WAYPOINTS} [x, y] points, got "
            f"{f'{n} points' if n is not None else repr(value)[:80]}"
        )
    return value


class _RouteSpec(Model):
    speed: Annotated[float, BeforeValidator(_speed)] = 0.5
    height: Annotated[float, BeforeValidator(_height)] = 0.3
    waypoints: Annotated[list[float_list(2, MAX_COORDINATE_M)], BeforeValidator(_waypoints)]


def forward_camera_pose(x: float, y: float, heading: float, height: float) -> np.ndarray:
    """wMc of a horizontal camera ``height`` above (x, y) looking along ``heading`` (rad): its z
    along the heading, its y down, its x to the right (REP 103's optical frame)."""
    h = np.array([math.cos(heading), math.sin(heading), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    M = np.eye(4)
    M[:3, :3] = np.column_stack([np.cross(down, h), down, h])
    M[:3, 3] = (x, y, height)
    return M


class Route:
    """A route file's content (see the module docstring)."""

    def __init__(self, waypoints: np.ndarray, speed: float = 0.5, height: float = 0.3) -> None:
        w = np.asarray(waypoints, dtype=float)
        steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2:
            raise ValueError(f"waypoints: expected (N >= 2, 2) points, got shape {w.shape}")
        if np.any(steps < 1e-6):
            i = int(np.argmax(steps < 1e-6))
            raise ValueError(f"waypoints[{i + 1}]: the same point as waypoints[{i}]")
        self.waypoints = w
        self.speed = _speed(speed)
        self.height = _height(height)

    @classmethod
    def load(cls, path: str | Path) -> Route:
        """Read a route file; ``ValueError`` naming the file and the field on bad content."""
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"route: file not found: {p}")
        spec = load_yaml(p)
        try:
            v = validate(_RouteSpec, spec, "route", prefixed=False)
            return cls(np.array(v.waypoints), v.speed, v.height)
        except ValueError as exc:
            raise ValueError(f"{p}: {exc}") from None

    @property
    def length(self) -> float:
        """The polyline's length (m)."""
        return float(np.sum(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)))

    def heading_at(self, i: int) -> float:
        """The heading (rad) of segment ``i`` (the last one for ``i`` past it)."""
        i = min(i, len(self.waypoints) - 2)
        d = self.waypoints[i + 1] - self.waypoints[i]
        return float(math.atan2(d[1], d[0]))

    def start_pose(self) -> np.ndarray:
        """wMc of the camera at the first waypoint, looking along the first segment."""
        x, y = self.waypoints[0]
        return forward_camera_pose(float(x), float(y), self.heading_at(0), self.height)

    def to_dict(self) -> dict[str, Any]:
        return {"speed": self.speed, "height": self.height, "waypoints": self.waypoints.tolist()}


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Each of ``points`` (M, 2)'s distance (m) to the polyline (N, 2): its nearest segment's."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    A = np.asarray(polyline, dtype=float)[:-1]
    D = np.diff(np.asarray(polyline, dtype=float), axis=0)
    out = np.full(len(P), np.inf)
    lengths2 = np.maximum(np.einsum("ij,ij->i", D, D), 1e-18)
    for start in range(0, len(P), 2048):  # (chunk, segments) at a time
        Q = P[start : start + 2048, None, :]
        t = np.clip(np.einsum("mnk,nk->mn", Q - A[None], D) / lengths2, 0.0, 1.0)
        nearest = A[None] + t[..., None] * D[None]
        out[start : start + 2048] = np.min(np.linalg.norm(Q - nearest, axis=2), axis=1)
    return out
