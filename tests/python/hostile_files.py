"""Calibration and scene files made to hang, exhaust or fool a reader (the second hardening
probe's reproductions), each with the fragment its one-line error must hold. Shared by the
calibration tests and the command line's error matrix."""

from __future__ import annotations

from pathlib import Path

#: a ROS-style YAML field that is 9 levels of 9 aliases: 9^9 values once expanded
ALIAS_CHAIN = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 9)
)

_ROS = (
    "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
    "  data: {K}\ndistortion_model: plumb_bob\n"
    "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {D}\n"
)
_K = "[600., 0., 320., 0., 600., 240., 0., 0., 1.]"


def ros_yaml(K: str = _K, D: str = "[-0.2, 0.04, 0., 0., 0.]") -> str:
    return _ROS.format(K=K, D=D)


def _opencv_xml(rows: int = 3, cols: int = 3, k: str = "600 0 320 0 600 240 0 0 1",
                d: str = "0 0 0 0 0", dcols: int = 5) -> str:  # fmt: skip
    return (
        '<?xml version="1.0"?>\n<opencv_storage>\n<image_width>640</image_width>\n'
        "<image_height>480</image_height>\n"
        f'<camera_matrix type_id="opencv-matrix"><rows>{rows}</rows><cols>{cols}</cols><dt>d</dt>'
        f"<data>{k}</data></camera_matrix>\n"
        f'<distortion_coefficients type_id="opencv-matrix"><rows>1</rows><cols>{dcols}</cols>'
        f"<dt>d</dt><data>{d}</data></distortion_coefficients>\n</opencv_storage>\n"
    )


_OPENCV_YAML_BAD_K = (
    "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: 5\n"
    "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
    "   data: [ 0., 0., 0., 0., 0. ]\n"
)


def _visp(kud: float) -> str:
    # px = 600 on 640x480: the image's corner is at r = 0.667 in normalized coordinates
    return (
        '<?xml version="1.0"?>\n<root><camera><name>c</name><image_width>640</image_width>'
        "<image_height>480</image_height><model><type>perspectiveProjWithDistortion</type>"
        f"<px>600</px><py>600</py><u0>320</u0><v0>240</v0><kud>{kud}</kud><kdu>0</kdu>"
        "</model></camera></root>\n"
    )


#: name -> (file name, text, a fragment of the error). Every one must be refused, quickly.
HOSTILE_CALIBRATIONS: dict[str, tuple[str, str, str]] = {
    "alias chain (distortion_model)": (
        "alias_model.yaml", ALIAS_CHAIN + ros_yaml().replace("plumb_bob", "*a8"), "a YAML alias"
    ),
    "alias chain (data)": (
        "alias_data.yaml", ALIAS_CHAIN + ros_yaml(D="*a8"), "a YAML alias (*a0)"
    ),
    "OpenCV YAML camera_matrix: 5": (
        "scalar_matrix.yaml", _OPENCV_YAML_BAD_K, "camera_matrix is not an OpenCV matrix"
    ),
    "OpenCV XML 3x3 with 5 values": (
        "short.xml", _opencv_xml(k="600 0 320 0 600"), "camera_matrix: 3 rows x 3 cols but 5"
    ),
    "OpenCV XML 100000x100000": (
        "huge.xml", _opencv_xml(rows=100000, cols=100000), "camera_matrix.rows: expected an integer"
    ),
    "ROS YAML 400-digit integer": (
        "digits.yaml", ros_yaml(K="[" + "9" * 400 + ", 0, 320, 0, 600, 240, 0, 0, 1]"),
        "camera_matrix.data[0]: expected a finite number",
    ),
    "camera.json nested 100000 deep": ("deep.json", "[" * 100_000, "nested too deeply"),
    "ROS YAML booleans in camera_matrix": (
        "bool_k.yaml", ros_yaml(K="[true, false, 320., 0., 600., 240., 0., 0., 1.]"),
        "camera_matrix.data[0]: expected a number, got True",
    ),
    "ROS YAML boolean in distortion": (
        "bool_d.yaml", ros_yaml(D="[true, 0., 0., 0., 0.]"),
        "distortion_coefficients.data[0]: expected a number, got True",
    ),
    "ViSP kud -1 folds back": ("kud1.xml", _visp(-1.0), "is not one-to-one inside the image"),
    "ViSP kud -2 folds back": ("kud2.xml", _visp(-2.0), "is not one-to-one inside the image"),
    "OpenCV k6 = 1e6": (
        "k6.xml", _opencv_xml(d="0 0 0 0 0 0 0 1e6", dcols=8), "is not one-to-one inside"
    ),
    "OpenCV k4 = -5": (
        "k4.xml", _opencv_xml(d="0 0 0 0 0 -5 0 0", dcols=8), "is not one-to-one inside"
    ),
}  # fmt: skip


def write_hostile_calibrations(folder: Path) -> dict[str, Path]:
    """Every file of :data:`HOSTILE_CALIBRATIONS` written into ``folder``: name -> path."""
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, (file, text, _) in HOSTILE_CALIBRATIONS.items():
        (folder / file).write_text(text)
        out[name] = folder / file
    return out


def _scene(photo: Path, texture: str = "center: [0.26, 0.26], width: 0.52", extra: str = "") -> str:
    return (
        "camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}\n"
        f"textures:\n  - {{image: {photo}, {texture}}}\n{extra}"
    )


def write_hostile_scenes(folder: Path, photo: Path) -> dict[str, tuple[Path, str]]:
    """Scene files on one photograph (an absolute path) that the scene reader must refuse:
    name -> (path, a fragment of the error)."""
    poses = "".join(
        f"    - [{0.01 * (i % 100)}, 0.2, 0.8, 3.14159, 0, 0]\n" for i in range(100_001)
    )
    cases = {
        "100001 listed poses": (
            _scene(photo, extra="acquisition:\n  poses:\n" + poses),
            "acquisition.poses: more than 10000 entries (entry 10001 at line 10006)",
        ),
        "an empty pose list": (
            _scene(photo, extra="acquisition: {poses: []}\n"), "acquisition.poses: an empty list"
        ),
        "width 1e-300": (
            _scene(photo, "center: [0.26, 0.26], width: 1e-300"),
            "textures[0].width: expected a finite number >= 1e-06",
        ),
        "spacing 1e-6": (
            _scene(photo, extra="acquisition: {spacing: 1e-6}\n"),
            "acquisition.spacing: 1e-06 m asks for",
        ),
        "pose 1e300": (
            _scene(photo, "pose: [1e300, 0, 1, 0, 0, 0], width: 0.5"),
            "textures[0].pose[0]: expected a number within +-100000, got 1e+300",
        ),
        "an alias": (
            _scene(photo, extra="acquisition: &a {height: 0.8}\ndemo: *a\n"), "a YAML alias (*a)"
        ),
    }  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for i, (name, (text, fragment)) in enumerate(cases.items()):
        path = folder / f"scene{i}.yaml"
        path.write_text(text)
        out[name] = (path, fragment)
    return out
