"""The options of the feature and match settings, shared by ``vmserv match`` and ``vmserv memory
build``: each defined here once, read back into the settings' records."""

from __future__ import annotations

import argparse

from vmserv.cli.arguments import integer
from vmserv.memory.build_settings import FeatureOptions
from vmserv.memory.feature_settings import FeatureSettings, descriptor_kinds, detector_kinds
from vmserv.memory.homography_estimation import ESTIMATORS
from vmserv.memory.matching import MatchSettings

__all__ = ["add_feature_options", "add_match_options", "feature_options"]


def add_feature_options(
    parser: argparse.ArgumentParser,
    defaults: FeatureSettings,
    detector_help: str,
    *,
    resumed: bool = False,
) -> None:
    """``--detector``, ``--descriptor``, ``--max-points``, defaulting to ``defaults``'; with
    ``resumed`` (a memory build), an option not given is None: a resumed memory keeps its own."""

    def default(value: object) -> object:
        return None if resumed else value

    shown = "{}, or a resumed memory's own" if resumed else "{}"
    parser.add_argument(
        "--detector",
        choices=detector_kinds(),
        default=default(defaults.detector.kind),
        help=detector_help,
    )
    parser.add_argument(
        "--descriptor",
        choices=descriptor_kinds(),
        default=default(defaults.descriptor.kind),
        help=f"descriptor (default {shown.format(defaults.descriptor.kind)}; the dog detector "
        "takes sift only)",
    )
    parser.add_argument(
        "--max-points",
        type=integer(1),
        default=default(defaults.max_points),
        help=f"points an image (default {shown.format(defaults.max_points)})",
    )


def feature_options(args: argparse.Namespace) -> FeatureOptions:
    """The feature options given (``--detector``, ``--descriptor``, ``--max-points``)."""
    return FeatureOptions(
        detector=args.detector, descriptor=args.descriptor, max_points=args.max_points
    )


def add_match_options(
    parser: argparse.ArgumentParser, defaults: MatchSettings, min_matches_help: str
) -> None:
    """``--estimator`` and ``--min-matches``, with the defaults of ``defaults``."""
    parser.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=defaults.estimator,
        help="robust homography estimator (default %(default)s)",
    )
    parser.add_argument(
        "--min-matches",
        type=integer(4),
        default=defaults.min_matches,
        help=min_matches_help,
    )
