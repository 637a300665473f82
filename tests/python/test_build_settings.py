"""The build's settings, one record: BuildSettings nesting the feature settings (a detector and
a descriptor, each the settings of its kind) and the match settings; errors that name the field
by its path; the records stores hold, written as they always were and read back; a build given
the settings object equals one given its fields."""

from __future__ import annotations

import json

import pytest
from memory_fixtures import FAST, assert_same_memory, snapshot

from vmserv.memory.build import build_memory
from vmserv.memory.build_settings import DEFAULT_FEATURE_SETTINGS, BuildSettings, FeatureOptions
from vmserv.memory.features import (
    DogSettings,
    FeatureSettings,
    HarrisSettings,
    InvariantsSettings,
    SiftSettings,
)
from vmserv.memory.matching import MatchSettings
from vmserv.memory.path_structure import ReconstructionSettings
from vmserv.sim.acquisition import AcquisitionSettings

# Records as stores hold them (the JSON of their meta table), written before the settings were
# nested: a DoG memory located from octave 0, and a Harris memory of the first version (no
# detector field) with invariants and its own quality.
DOG_RECORD = (
    '{"descriptor": "sift", "max_points": 1000, "min_distance_px": 7.0, "quality": 0.005, '
    '"harris_k": 0.04, "block_size": 3, "border_px": 12, "sift_size_px": 12.0, '
    '"invariant_scales": [1.5, 2.25, 3.4, 5.1, 7.6], "detector": "dog", "dog_first_octave": 0}'
)
HARRIS_RECORD = (
    '{"descriptor": "invariants", "max_points": 500, "min_distance_px": 7.0, "quality": 0.01, '
    '"harris_k": 0.04, "block_size": 3, "border_px": 12, "sift_size_px": 12.0, '
    '"invariant_scales": [1.5, 2.25, 3.4, 5.1, 7.6]}'
)
MATCH_RECORD = (
    '{"ratio": 0.8, "mutual": true, "threshold_px": 2.5, "max_iterations": 2000, '
    '"min_matches": 12, "seed": 0, "refine": true}'
)


def test_old_records_read_back_and_are_written_as_they_were():
    dog = FeatureSettings.from_dict(json.loads(DOG_RECORD))
    assert dog == FeatureSettings(
        detector=DogSettings(first_octave=0), descriptor=SiftSettings(), max_points=1000
    )
    assert json.dumps(dog.to_dict()) == DOG_RECORD
    harris = FeatureSettings.from_dict(json.loads(HARRIS_RECORD))
    assert harris.detector == HarrisSettings(quality=0.01)
    assert harris.descriptor == InvariantsSettings() and harris.max_points == 500
    assert json.dumps(harris.to_dict()) == HARRIS_RECORD
    match = MatchSettings.from_dict(json.loads(MATCH_RECORD))
    assert match == MatchSettings(refine=True) and match.estimator == "msac"
    assert json.dumps(match.to_dict()) == MATCH_RECORD


def test_a_record_keeps_the_parameters_of_the_kinds_in_use_only():
    # A DoG memory's record holds the Harris parameters too (the record is flat): they do not
    # change its features, so a non-default one reads as the same settings.
    record = json.loads(DOG_RECORD)
    record["quality"] = 0.02
    assert FeatureSettings.from_dict(record) == FeatureSettings.from_dict(json.loads(DOG_RECORD))
    with pytest.raises(ValueError, match=r"^feature settings: unknown field\(s\) 'octaves'"):
        FeatureSettings.from_dict({**record, "octaves": 9})
    with pytest.raises(ValueError, match=r"^feature settings.detector.octave_layers: expected"):
        FeatureSettings.from_dict({**record, "dog_octave_layers": 0})


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"shortlist_k": 0}, "memory build.shortlist_k: expected an integer >= 1, got 0"),
        ({"pairs": "some"}, "memory build.pairs: expected one of ('auto', 'all', 'shortlist')"),
        ({"index": "faiss"}, "memory build.index: expected one of ('auto', 'vocabulary', 'flann')"),
        ({"keyframe_overlap": 1.5}, "memory build.keyframe_overlap: expected a finite number > 0"),
        ({"match_settings": {"ratio": 2}}, "memory build.match_settings.ratio: expected a finite"),
        (
            {"feature_settings": {"detector": {"kind": "harris", "quality": 0}}},
            "memory build.feature_settings.detector.quality: expected a finite number > 0.0",
        ),
        (
            {"feature_settings": {"descriptor": "surf"}},
            "memory build.feature_settings.descriptor: expected one of ('sift', 'invariants'",
        ),
        ({"feature_options": {"max_points": 0}}, "memory build.feature_options.max_points:"),
        ({"batch": 4}, "memory build: unknown field(s) 'batch'; allowed: batch_size, camera"),
    ],
)
def test_build_settings_errors_name_the_field(fields, message):
    with pytest.raises(ValueError) as err:
        BuildSettings(**fields)
    assert str(err.value).startswith(message), str(err.value)


def test_the_stage_settings_name_their_fields():
    for make, message in [
        (lambda: MatchSettings(min_matches=3), "match settings.min_matches: expected an integer"),
        (lambda: DogSettings(octave_layers=11), "dog detector.octave_layers: expected an integer"),
        (lambda: SiftSettings(size_px=0), "sift descriptor.size_px: expected a finite number > 0"),
        (lambda: AcquisitionSettings(height=0.02), "acquisition.height_jitter: must be smaller"),
        (lambda: AcquisitionSettings(seed=1.5), "acquisition.seed: expected an integer >= 0"),
        (lambda: ReconstructionSettings(min_parallax_deg=90), "reconstruction settings."),
    ]:
        with pytest.raises(ValueError) as err:
            make()
        assert str(err.value).startswith(message), str(err.value)


def test_feature_options_replace_the_kinds_and_keep_their_settings():
    octave0 = FeatureSettings(detector=DogSettings(first_octave=0))
    assert FeatureOptions(detector="dog", max_points=50).apply(octave0) == octave0.replace(
        max_points=50
    )  # the same kind keeps its settings
    # another descriptor moves DoG points (described by SIFT only) to Harris points
    assert FeatureOptions(descriptor="invariants").apply(DEFAULT_FEATURE_SETTINGS) == (
        FeatureSettings(detector="harris", descriptor="invariants")
    )
    with pytest.raises(ValueError, match="'dog' detector describes its points with 'sift'"):
        FeatureOptions(detector="dog", descriptor="invariants").apply(FeatureSettings())


def test_a_build_given_the_settings_equals_one_given_their_fields(
    small_base, small_memory, tmp_path
):
    settings = BuildSettings(feature_settings=FAST, batch_size=5, match_settings=None)
    rep = build_memory(small_base, tmp_path / "mem", settings)
    assert rep.num_images == 8 and rep.candidate_pairs == 28
    assert_same_memory(snapshot(tmp_path / "mem"), snapshot(small_memory))
    # fields given beside the settings replace theirs: here a resumed store refuses another
    with pytest.raises(ValueError, match="was built with another match_settings"):
        build_memory(small_base, tmp_path / "mem", settings, match_settings={"min_matches": 20})


def test_a_registered_kind_s_settings_are_checked_and_recorded(monkeypatch):
    import numpy as np

    from vmserv.memory import feature_settings
    from vmserv.memory.feature_settings import DescriptorSettings, register_descriptor
    from vmserv.memory.features import extract_features
    from vmserv.schema import integer_in

    class PatchSettings(DescriptorSettings):
        where = "patch descriptor"
        kind: str = "patch"
        side: integer_in(1, 15) = 3

    def patches(img, pts, s):  # the grey levels of a side x side patch a point
        r = s.side // 2
        uv = np.clip(np.rint(pts).astype(int), r, [img.shape[1] - r - 1, img.shape[0] - r - 1])
        rows = [img[v - r : v + r + 1, u - r : u + r + 1].ravel() for u, v in uv]
        return np.asarray(rows, np.float32).reshape(len(pts), s.side**2)

    monkeypatch.setattr(feature_settings, "_DESCRIBERS", dict(feature_settings._DESCRIBERS))
    register_descriptor("patch", patches, settings=PatchSettings)
    fs = FeatureSettings(descriptor={"kind": "patch", "side": 5}, max_points=50)
    assert fs.descriptor == PatchSettings(side=5) and fs.to_dict()["patch_side"] == 5
    assert FeatureSettings.from_dict(fs.to_dict()) == fs
    image = np.zeros((120, 160), np.uint8)
    image[40:80, 50:110] = 255
    assert extract_features(image, fs).descriptors.shape[1] == 25
    with pytest.raises(ValueError, match=r"^feature settings.descriptor.side: expected an integer"):
        FeatureSettings(descriptor={"kind": "patch", "side": 16})
    with pytest.raises(ValueError, match="the settings must be a DescriptorSettings"):
        register_descriptor("other", patches, settings=dict)
