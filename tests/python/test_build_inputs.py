"""Bad inputs to a build and to a plan: folder entries, camera.json, empty bases, image sizes,
image path files, sizes that would ask for terabytes (exact messages and exit statuses)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from vmserv import cli
from vmserv.geometry.camera import MAX_IMAGE_PIXELS, Camera
from vmserv.memory.store import MemoryStore


def build(src: Path, out: Path) -> int:
    return cli.main(["memory", "build", str(src), "--out", str(out), "--quiet",
                     "--max-points", "300"])  # fmt: skip


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ": error: " in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def base(small_base, tmp_path) -> Path:
    return Path(shutil.copytree(small_base, tmp_path / "base"))


@pytest.mark.slow
def test_folders_and_broken_links_named_like_images_are_skipped(base, tmp_path, capsys):
    images = base / "images"
    (images / "subdir.png").mkdir()
    (images / "gone.png").symlink_to(tmp_path / "nowhere.png")
    mem = tmp_path / "mem"
    assert build(base, mem) == 0
    out = capsys.readouterr().out
    assert f"skipped {images / 'subdir.png'}: a folder, not an image file" in out
    assert f"skipped {images / 'gone.png'}: a broken symbolic link" in out
    assert "8 images (8 new, 0 already done, 2 unreadable)" in out
    with MemoryStore(mem) as s:
        assert len(s.failures()) == 2 and s.build_state()["images_listed"] == 10


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"px": float("nan")}, "camera.px: expected a finite number, got nan"),
        ({"width": 0}, "camera.width: expected a positive integer (pixels), got 0"),
        ({"width": 10**6, "height": 10**6}, "is larger than the 1e+08 pixels vmserv allocates"),
    ],
)
def test_a_bad_camera_json_stops_the_build(base, tmp_path, capsys, change, expected):
    cam = json.loads((base / "camera.json").read_text())
    cam.update(change)
    (base / "camera.json").write_text(json.dumps(cam))  # NaN is written as NaN
    assert build(base, tmp_path / "mem") == 2
    line = error_line(capsys)
    assert f"camera intrinsics {base / 'camera.json'}: " in line and expected in line
    assert not (tmp_path / "mem").exists()


def test_an_empty_base_stops_the_build(base, tmp_path, capsys):
    for p in (base / "images").iterdir():
        p.unlink()
    assert build(base, tmp_path / "mem") == 2
    assert f"memory build: no image file in {base / 'images'} (looked for .png" in error_line(
        capsys
    )
    assert not (tmp_path / "mem").exists()


def test_a_base_without_a_readable_image_stops_the_build(base, tmp_path, capsys):
    for p in (base / "images").iterdir():
        p.write_bytes(b"not an image")
    assert build(base, tmp_path / "mem") == 2
    line = error_line(capsys)
    assert f"memory build: none of the 8 image files in {base / 'images'} could be read" in line
    assert "(first: " in line and "not a decodable image" in line


def test_camera_size_limit_is_checked_before_allocating():
    with pytest.raises(ValueError, match=r"camera: width x height: an image of 1000000x1000000"):
        Camera.from_dict(dict(px=1, py=1, u0=0, v0=0, width=10**6, height=10**6))
    n = int(MAX_IMAGE_PIXELS**0.5)
    assert Camera.from_dict(dict(px=1, py=1, u0=0, v0=0, width=n, height=n)).width == n


def test_images_of_another_size_are_refused_with_a_reason(small_memory, small_base, tmp_path,
                                                          capsys):  # fmt: skip
    img = cv2.imread(str(small_base / "images" / "0002.png"), cv2.IMREAD_GRAYSCALE)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(img, (320, 240)))
    good = small_base / "images" / "0001.png"
    argv = ["plan", str(small_memory), "--initial", str(good), "--desired", str(small),
            "--out", str(tmp_path / "p")]  # fmt: skip
    assert cli.main(argv) == 2
    assert error_line(capsys).endswith(
        "plan: the desired image: the image is 320x240, the memory's camera takes 640x480 images"
    )
    assert not (tmp_path / "p.npz").exists()
    assert cli.main(["memory", "locate", str(small_memory), str(small)]) == 2
    assert error_line(capsys).endswith(
        "query image: the image is 320x240, the memory's camera takes 640x480 images"
    )


def test_a_corrupt_image_path_file_is_named(small_memory, tmp_path, capsys):
    bad = tmp_path / "path.npz"
    bad.write_bytes(b"PK\x03\x04 this is no zip archive")
    argv = ["memory", "show", str(small_memory), "--out", str(tmp_path / "g.png"),
            "--path", str(bad)]  # fmt: skip
    assert cli.main(argv) == 2
    assert f"image path {bad}: not a readable image path file (" in error_line(capsys)
    np.savez(bad, other=np.zeros(3))  # a valid npz, but not an image path
    assert cli.main(argv) == 2
    assert "not a readable image path file (KeyError" in error_line(capsys)


@pytest.mark.parametrize("content", ["{}", "[]", '{"scenes": []}', "not json"])
def test_reproduce_rewrite_refuses_what_is_not_its_results(tmp_path, capsys, content):
    (tmp_path / "results.json").write_text(content)
    assert cli.main(["reproduce", "--rewrite", "--out", str(tmp_path)]) == 2
    line = error_line(capsys)
    assert str(tmp_path / "results.json") in line
    assert ("not valid JSON" if content == "not json" else "not the results of vmserv") in line
    assert (tmp_path / "results.json").read_text() == content
