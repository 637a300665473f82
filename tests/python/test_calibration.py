"""Calibration files (ViSP's XML, OpenCV's YAML/XML, camera.json) and the undistortion to the
pinhole camera, checked against the models' equations written here and against OpenCV."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hostile_files import HOSTILE_CALIBRATIONS, ros_yaml, write_hostile_calibrations
from isolated import run_ok

from vmserv.geometry.calibration import Calibration, load_calibration
from vmserv.geometry.camera import Camera

CAM = Camera(px=600.0, py=590.0, u0=322.0, v0=238.0, width=640, height=480)

# The example of ViSP's vpXmlParserCamera documentation (two models of one camera).
VISP_XML = """<?xml version="1.0"?>
<root>
  <camera>
    <name>myCamera</name>
    <image_width>640</image_width>
    <image_height>480</image_height>
    <model>
      <type>perspectiveProjWithoutDistortion</type>
      <px>1129.0</px>
      <py>1130.6</py>
      <u0>317.9</u0>
      <v0>229.1</v0>
    </model>
    <model>
      <type>perspectiveProjWithDistortion</type>
      <px>1089.9</px>
      <py>1090.1</py>
      <u0>326.1</u0>
      <v0>230.5</v0>
      <kud>-0.196</kud>
      <kdu>0.204</kdu>
    </model>
  </camera>
</root>
"""


def _grid(cam: Camera, n: int = 15) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0, cam.width - 1, n), np.linspace(0, cam.height - 1, n))
    return np.column_stack([u.ravel(), v.ravel()])


def _opencv_distort(uv, cam: Camera, d) -> np.ndarray:
    """OpenCV's model (k1 k2 p1 p2 k3) written out: ideal pixels -> recorded pixels."""
    k1, k2, p1, p2, k3 = d
    x = (uv[:, 0] - cam.u0) / cam.px
    y = (uv[:, 1] - cam.v0) / cam.py
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([cam.u0 + cam.px * xd, cam.v0 + cam.py * yd])


def test_visp_xml_reads_the_distortion_model(tmp_path):
    f = tmp_path / "cam.xml"
    f.write_text(VISP_XML)
    cal = load_calibration(f)
    assert cal.model == "visp" and cal.name == "myCamera"
    c = cal.camera
    assert (c.px, c.py, c.u0, c.v0, c.width, c.height) == (1089.9, 1090.1, 326.1, 230.5, 640, 480)
    assert cal.distortion == (-0.196, 0.0, 0.0, 0.0, 0.0) and cal.kdu == 0.204


def test_visp_xml_without_distortion_is_a_pinhole_camera(tmp_path):
    text = VISP_XML.split("<model>")[0] + "<model>" + VISP_XML.split("<model>")[1]
    text = text.rsplit("</model>", 1)[0] + "</model></camera></root>"
    f = tmp_path / "cam.xml"
    f.write_text(text)
    cal = load_calibration(f)
    assert not cal.has_distortion and cal.camera.px == 1129.0
    assert cal.pinhole() == cal.camera


def test_visp_model_is_opencv_k1_and_its_inverse_beats_kdu():
    """ViSP's equations written here: u = u0 + px x (1 + kud r^2) (undistorted -> distorted);
    x = (u - u0)(1 + kdu r_d^2) / px (ViSP's approximate inverse)."""
    kud, kdu = -0.196, 0.204
    cam = Camera(px=1089.9, py=1090.1, u0=326.1, v0=230.5, width=640, height=480)
    cal = Calibration(camera=cam, distortion=(kud, 0, 0, 0, 0), model="visp", kdu=kdu)
    uv = _grid(cam)
    x, y = (uv[:, 0] - cam.u0) / cam.px, (uv[:, 1] - cam.v0) / cam.py
    r2 = x * x + y * y
    visp_raw = np.column_stack(
        [cam.u0 + cam.px * x * (1 + kud * r2), cam.v0 + cam.py * y * (1 + kud * r2)]
    )
    np.testing.assert_allclose(cal.distort_points(uv, cam), visp_raw, atol=1e-9)
    np.testing.assert_allclose(cal.undistort_points(visp_raw, cam), uv, atol=1e-6)
    # ViSP's kdu conversion of the same raw pixels lands near, not exactly on, the truth
    xd, yd = (visp_raw[:, 0] - cam.u0) / cam.px, (visp_raw[:, 1] - cam.v0) / cam.py
    rd2 = xd * xd + yd * yd
    kdu_uv = np.column_stack(
        [cam.u0 + cam.px * xd * (1 + kdu * rd2), cam.v0 + cam.py * yd * (1 + kdu * rd2)]
    )
    kdu_err = np.abs(kdu_uv - uv).max()
    assert 0.0 < kdu_err < 1.0


@pytest.mark.parametrize("suffix", [".yaml", ".xml"])
def test_opencv_files_read(tmp_path, suffix):
    f = tmp_path / f"calib{suffix}"
    K = np.array([[610.5, 0, 318.2], [0, 611.0, 241.7], [0, 0, 1]])
    D = np.array([[-0.28, 0.09, 0.0012, -0.0007, -0.01]])
    fs = cv2.FileStorage(str(f), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D)
    fs.release()
    cal = load_calibration(f)
    assert cal.model == "opencv"
    np.testing.assert_array_equal(cal.K, K)
    np.testing.assert_array_equal(cal.dist_coeffs, D.ravel())
    assert (cal.camera.width, cal.camera.height) == (640, 480)


def test_plain_yaml_as_ros_writes_it(tmp_path):
    f = tmp_path / "ost.yaml"
    f.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: narrow\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [612.1, 0, 321.5, 0, 611.8, 239.2, 0, 0, 1]\n"
        "distortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.21, 0.04, 0.001, 0, 0]\n"
    )
    cal = load_calibration(f)
    assert (cal.camera.px, cal.camera.py, cal.camera.u0, cal.camera.v0) == (
        612.1,
        611.8,
        321.5,
        239.2,
    )
    assert cal.distortion == (-0.21, 0.04, 0.001, 0.0, 0.0)
    fisheye = f.read_text().replace("plumb_bob", "equidistant")
    f.write_text(fisheye)
    with pytest.raises(ValueError, match=f"{f}: distortion_model equidistant is not read"):
        load_calibration(f)
    f.write_text("image_width: 640\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 2]\n")
    with pytest.raises(ValueError, match=f"{f}: camera_matrix: 3 rows x 3 cols but 2 values"):
        load_calibration(f)


def test_camera_json_reads_as_today_and_with_distortion(tmp_path):
    plain = tmp_path / "camera.json"
    CAM.save(plain)
    cal = load_calibration(tmp_path)
    assert cal.camera == Camera.load(plain) and not cal.has_distortion
    assert cal.pinhole() == cal.camera and cal.undistorter().identity
    img = np.arange(480 * 640, dtype=np.uint8).reshape(480, 640)
    assert cal.undistorter().image(img) is img
    d = tmp_path / "d.json"
    d.write_text(json.dumps({**CAM.to_dict(), "distortion": [-0.2, 0.05, 0, 0]}))
    cal = load_calibration(d)
    assert cal.has_distortion and cal.distortion == (-0.2, 0.05, 0.0, 0.0)
    assert Calibration.from_dict(json.loads(json.dumps(cal.to_dict()))) == cal


def test_undistort_points_against_opencv_and_the_model():
    d = (-0.31, 0.12, 0.0015, -0.001, -0.02)
    cal = Calibration(camera=CAM, distortion=d, model="opencv")
    ideal = _grid(CAM)
    raw = _opencv_distort(ideal, CAM, d)
    np.testing.assert_allclose(cal.distort_points(ideal, CAM), raw, atol=1e-9)
    ours = cal.undistort_points(raw, CAM)
    np.testing.assert_allclose(ours, ideal, atol=1e-6)
    theirs = cv2.undistortPoints(raw.reshape(-1, 1, 2), cal.K, np.array(d), P=cal.K)
    # OpenCV's default (5 fixed-point iterations) agrees to within its own accuracy
    assert np.abs(theirs.reshape(-1, 2) - ours).max() < 0.5
    assert np.abs(raw - ideal).max() > 20  # the distortion is not negligible


def _chessboard(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """A pinhole image of a 9x6-inner-corner chessboard facing the camera, and its corners."""
    sq = 40
    board = np.full((7 * sq + 2 * sq, 10 * sq + 2 * sq), 255, np.uint8)
    for r in range(7):
        for c in range(10):
            if (r + c) % 2 == 0:
                board[sq + r * sq : sq + (r + 1) * sq, sq + c * sq : sq + (c + 1) * sq] = 0
    corners = np.array(
        [(sq + c * sq - 0.5, sq + r * sq - 0.5) for r in range(1, 7) for c in range(1, 10)],
        float,
    )
    # the board's pixels -> image pixels: a scale and shift (fronto-parallel)
    s = 1.1
    H = np.array([[s, 0, cam.u0 - s * board.shape[1] / 2], [0, s, cam.v0 - s * board.shape[0] / 2]])
    img = cv2.warpAffine(board, H, (cam.width, cam.height), flags=cv2.INTER_AREA, borderValue=255)
    return img, corners @ H[:, :2].T + H[:, 2]


def test_an_undistorted_image_shows_the_pinhole_geometry():
    d = (-0.35, 0.13, 0.0, 0.0, -0.02)
    cal = Calibration(camera=CAM, distortion=d, model="opencv")
    ideal, truth = _chessboard(CAM)
    # the recorded image: each raw pixel shows the ideal image where OpenCV undistorts it
    ur, vr = np.meshgrid(
        np.arange(CAM.width, dtype=np.float64), np.arange(CAM.height, dtype=np.float64)
    )
    raw_px = np.column_stack([ur.ravel(), vr.ravel()]).reshape(-1, 1, 2)
    at = (
        cv2.undistortPointsIter(
            raw_px,
            cal.K,
            np.array(d),
            None,
            cal.K,
            (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10),
        )
        .reshape(CAM.height, CAM.width, 2)
        .astype(np.float32)
    )
    raw = cv2.remap(ideal, at[..., 0], at[..., 1], cv2.INTER_LINEAR, borderValue=255)
    assert cal.pinhole() == CAM  # barrel: the calibration's own intrinsics
    und = cal.undistorter().image(raw, "raw.png")

    def corners(img):
        ok, c = cv2.findChessboardCorners(img, (9, 6))
        assert ok
        c = cv2.cornerSubPix(img, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS, 50, 1e-3))
        return c.reshape(-1, 2)

    def err(c):
        return np.linalg.norm(c[:, None] - truth[None], axis=2).min(axis=1)

    assert err(corners(und)).max() < 0.3
    assert err(corners(raw)).max() > 3.0


def test_pincushion_pinhole_zooms_until_every_pixel_is_recorded():
    cal = Calibration(camera=CAM, distortion=(0.25, 0, 0, 0, 0))
    pin = cal.pinhole()
    assert pin.px / CAM.px == pytest.approx(pin.py / CAM.py) and pin.px > CAM.px
    border = np.array([[0, 0], [639, 0], [0, 479], [639, 479], [320, 0], [0, 240]], float)
    raw = cal.distort_points(border, pin)
    assert raw.min() >= -0.5 and raw[:, 0].max() <= 639.5 and raw[:, 1].max() <= 479.5
    wider = pin.model_copy(update={"px": pin.px * 0.99, "py": pin.py * 0.99})
    raw = cal.distort_points(border, wider)
    assert raw.min() < -0.5 or raw[:, 0].max() > 639.5 or raw[:, 1].max() > 479.5


def test_an_image_of_another_size_is_refused_naming_it():
    cal = Calibration(camera=CAM, distortion=(-0.2, 0, 0, 0, 0))
    with pytest.raises(ValueError, match=r"frame_7\.png: the image is 320x240, .* 640x480"):
        cal.undistorter(what="calib.xml").image(np.zeros((240, 320), np.uint8), "frame_7.png")


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("c.xml", "<root><camera>", "not well-formed XML"),
        ("c.xml", "<calib><px>1</px></calib>", "neither ViSP's"),
        ("c.yaml", "\x00\x01 garbage", "not a file OpenCV's FileStorage reads"),
        ("c.json", "{", "not valid JSON"),
        ("c.txt", "px 1", "unknown format .txt"),
        ("c.xml", VISP_XML.replace("<kud>-0.196</kud>", "<kud>x</kud>"), "<kud> is not a number"),
        ("c.xml", VISP_XML.replace("<image_width>640</image_width>", ""), "missing <image_width>"),
        (
            "c.xml",
            VISP_XML.replace("perspectiveProjWith", "ProjWithKannalaBrandt"),
            "no perspectiveProjWithDistortion",
        ),
        ("c.xml", VISP_XML.replace("<px>1089.9</px>", "<px>-3</px>"), "px: expected a positive"),
        (
            "c.xml",
            VISP_XML.replace("</camera>", "</camera><camera><name>b</name></camera>"),
            "holds 2 cameras",
        ),
        ("c.json", json.dumps({**CAM.to_dict(), "distortion": [1, 2, 3]}), "got 3"),
    ],
)
def test_bad_calibration_files_name_the_file(tmp_path, name, text, message):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ValueError) as info:
        load_calibration(f)
    assert str(f) in str(info.value) and message in str(info.value)


def test_opencv_file_missing_a_field_names_it(tmp_path):
    f = tmp_path / "c.yaml"
    fs = cv2.FileStorage(str(f), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", np.eye(3))
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    with pytest.raises(ValueError, match=f"{f}: missing or non-numeric image_width"):
        load_calibration(f)
    with pytest.raises(FileNotFoundError, match="calibration file not found"):
        load_calibration(tmp_path / "none.xml")


@pytest.mark.slow
def test_hostile_calibration_files_are_refused_naming_file_and_field(tmp_path):
    """Files that hung (aliases), ran out of memory (100000 x 100000), ended as unexpected
    errors (OpenCV assertions, OverflowError, RecursionError) or were read with a lens model
    that folds back inside the image: each a ValueError naming the file and what is wrong, in a
    child interpreter so that a hang fails this test and not the suite."""
    files = write_hostile_calibrations(tmp_path)
    out = run_ok(
        f"""
        import json
        from vmserv.geometry.calibration import load_calibration
        out = {{}}
        for name, path in {json.dumps({k: str(v) for k, v in files.items()})}.items():
            try:
                load_calibration(path)
                out[name] = "accepted"
            except ValueError as exc:
                out[name] = str(exc)
        print(json.dumps(out))
        """,
        timeout=90,
    )
    errors = json.loads(out)
    for name, (file, _, fragment) in HOSTILE_CALIBRATIONS.items():
        assert errors[name].startswith(f"camera calibration {tmp_path / file}: "), errors[name]
        assert fragment in errors[name], (name, errors[name])


@pytest.mark.parametrize("kud", [-0.196, -0.3, 0.3])
def test_a_lens_model_that_stays_one_to_one_is_read(tmp_path, kud):
    # the same camera as the folding ones (px 600 on 640x480, corner at r = 0.667):
    # r (1 + kud r^2) rises over the whole image when 1 + 3 kud r^2 > 0
    f = tmp_path / "c.xml"
    f.write_text(HOSTILE_CALIBRATIONS["ViSP kud -1 folds back"][1].replace("-1.0", str(kud)))
    cal = load_calibration(f)
    assert cal.distortion[0] == kud


def test_exponent_numbers_in_a_ros_yaml_are_numbers(tmp_path):
    f = tmp_path / "ost.yaml"
    f.write_text(
        ros_yaml(K="[6e2, 0, 3.2e2, 0, 6E+2, 240, 0, 0, 1]", D="[-2e-1, 4e-2, 1e-6, 0, 0]")
    )
    cal = load_calibration(f)
    assert (cal.camera.px, cal.camera.u0, cal.camera.py) == (600.0, 320.0, 600.0)
    assert cal.distortion == (-0.2, 0.04, 1e-6, 0.0, 0.0)
