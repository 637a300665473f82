"""Image paths through a 3D scene with their local structure from simulator truth (the builder
is :func:`vmserv.testing.ground_truth_path_3d`)."""

from vmserv.testing import ground_truth_path_3d as truth_path
from vmserv.testing import lift_to_scene as lift

__all__ = ["lift", "truth_path"]
