"""The visual memory (Section II): from a folder of images to an image path.

Above ``geometry`` and ``sim`` (it reads the image folders the acquisition writes, never the
scene), below ``control`` (whose controller reads the :class:`ImagePath` made here). Data flows
one way through its modules:

- :mod:`~vmserv.memory.features`: Harris (or DoG, :mod:`~vmserv.memory.scale_invariant_features`)
  points and their descriptors; :mod:`~vmserv.memory.feature_settings`: the registries of
  detector and descriptor kinds (:func:`register_detector`, :func:`register_descriptor`) and
  :class:`FeatureSettings`.
- :mod:`~vmserv.memory.homography_estimation`: the robust (and optionally exact) homography.
- :mod:`~vmserv.memory.matching`: robust pairwise matching (a homography) and the graph.
- :mod:`~vmserv.memory.image_pair`, :mod:`~vmserv.memory.match_drawing`: two images matched
  (``vmserv match``) and their picture.
- :mod:`~vmserv.memory.retrieval`: the k-NN voting index.
- :mod:`~vmserv.memory.image_index`: the vocabulary-tree index of large memories, saved in the
  store.
- :mod:`~vmserv.memory.store`: the memory folder (SQLite and grey image copies).
- :mod:`~vmserv.memory.build`: :func:`build_memory`, the resumable offline construction, and its
  settings (:class:`BuildSettings`, :mod:`~vmserv.memory.build_settings`).
- :mod:`~vmserv.memory.distributed_build`: the same build with its tasks on a Dask cluster.
- :mod:`~vmserv.memory.visual_memory`: :class:`VisualMemory` opened for reading and
  :meth:`VisualMemory.locate`.
- :mod:`~vmserv.memory.planning`: :func:`plan_path`, Dijkstra in the graph and the chained ids.
- :mod:`~vmserv.memory.image_path`: :class:`ImagePath`, what the controller follows.
- :mod:`~vmserv.memory.graph_drawing`: :func:`draw_graph`, the picture of the graph.
"""

from __future__ import annotations

from vmserv.memory.build import BuildReport, BuildSettings, build_memory
from vmserv.memory.features import (
    Features,
    FeatureSettings,
    descriptor_kinds,
    detector_kinds,
    extract_features,
    register_descriptor,
    register_detector,
)
from vmserv.memory.graph_drawing import draw_graph
from vmserv.memory.image_index import VocabularyTreeIndex
from vmserv.memory.image_path import ImagePath
from vmserv.memory.matching import MatchSettings, PairMatch, match_features
from vmserv.memory.planning import NoPathError, chain_point_ids, plan_path, summary
from vmserv.memory.retrieval import RetrievalIndex
from vmserv.memory.store import MemoryStore
from vmserv.memory.visual_memory import Location, NotLocatedError, VisualMemory

__all__ = [
    "BuildReport",
    "BuildSettings",
    "FeatureSettings",
    "Features",
    "ImagePath",
    "Location",
    "MatchSettings",
    "MemoryStore",
    "NoPathError",
    "NotLocatedError",
    "PairMatch",
    "RetrievalIndex",
    "VisualMemory",
    "VocabularyTreeIndex",
    "build_memory",
    "chain_point_ids",
    "descriptor_kinds",
    "detector_kinds",
    "draw_graph",
    "extract_features",
    "match_features",
    "plan_path",
    "register_descriptor",
    "register_detector",
    "summary",
]
