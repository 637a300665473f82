"""The build's settings as a memory's store records them: its ``feature_settings`` and
``match_settings`` entries, JSON mappings.

The feature settings are recorded flat, one name a parameter (:data:`FEATURE_RECORD`): the
parameters of the detector and the descriptor in use, and those of the other built-in kinds at
their defaults. The fields added to an entry after the store's first version
(:data:`LATER_FIELDS`) are left out while at their defaults, so that a store built before them
still resumes and reads the same; an entry without them reads their defaults.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FEATURE_RECORD", "LATER_FIELDS", "without_later_defaults"]

#: The fields of each entry added after the store's first version.
LATER_FIELDS: dict[str, tuple[str, ...]] = {
    "feature_settings": (
        "detector",
        "dog_contrast_threshold",
        "dog_edge_threshold",
        "dog_octave_layers",
        "dog_first_octave",
    ),
    "match_settings": ("estimator", "refine"),
}

#: The names of the feature settings' entry, in its order, each with where its value is in
#: ``FeatureSettings``: ``(name, part, kind, field)``, the ``field`` of the ``part``'s
#: settings (``"detector"`` or ``"descriptor"``) when the part is of that ``kind``; a kind of
#: None is the part's kind itself, a part of None a field of ``FeatureSettings``. A kind
#: registered beside these records its fields as ``KIND_FIELD``.
FEATURE_RECORD: tuple[tuple[str, str | None, str | None, str], ...] = (
    ("descriptor", "descriptor", None, "kind"),
    ("max_points", None, None, "max_points"),
    ("min_distance_px", "detector", "harris", "min_distance_px"),
    ("quality", "detector", "harris", "quality"),
    ("harris_k", "detector", "harris", "k"),
    ("block_size", "detector", "harris", "block_size"),
    ("border_px", "detector", "harris", "border_px"),
    ("sift_size_px", "descriptor", "sift", "size_px"),
    ("invariant_scales", "descriptor", "invariants", "scales"),
    ("detector", "detector", None, "kind"),
    ("dog_contrast_threshold", "detector", "dog", "contrast_threshold"),
    ("dog_edge_threshold", "detector", "dog", "edge_threshold"),
    ("dog_octave_layers", "detector", "dog", "octave_layers"),
    ("dog_first_octave", "detector", "dog", "first_octave"),
)


def without_later_defaults(entry: str, record: dict[str, Any], defaults: dict[str, Any]) -> dict:
    """``record`` (an ``entry`` of :data:`LATER_FIELDS`) without its later fields that equal
    their ``defaults``."""
    later = LATER_FIELDS[entry]
    return {k: v for k, v in record.items() if k not in later or v != defaults[k]}
