"""Where base images and recorded sequences come from: an image folder or a video file, and
the choice of the frames a memory keeps (every k-th, or key frames by overlap).

:class:`ImageSource` opens either; :meth:`ImageSource.images` lists the images of a memory
build, :meth:`ImageSource.frames` yields the undistorted frames of a replay. Key frames
(:func:`select_keyframes`): a frame's overlap with the last key frame is measured by tracking
the key frame's corners (OpenCV's pyramidal KLT with a forward-backward check) and fitting a
homography (``cv2.findHomography``, RANSAC); when the overlap drops below the threshold, the last
frame still above it becomes the next key frame, so consecutive key frames overlap by at least
the threshold. The geometry runs on undistorted frames (the pinhole camera, see
:mod:`vmserv.geometry.calibration`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vmserv.geometry.calibration import Undistorter
from vmserv.memory.bag_source import (
    IMAGE_TYPES,
    bag_frames,
    bag_topics,
    check_image_topic,
    is_bag,
)
from vmserv.memory.matching import homography_overlap
from vmserv.schema import check_int, check_number

__all__ = [
    "DEFAULT_KEYFRAME_OVERLAP",
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "ImageSource",
    "OverlapTracker",
    "SourceImage",
    "is_video",
    "list_images",
    "read_grey",
    "read_video",
    "select_keyframes",
]

_log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
#: The key-frame overlap a video's memory uses when neither every-k nor an overlap is given.
DEFAULT_KEYFRAME_OVERLAP = 0.6


def is_video(path: str | Path) -> bool:
    """Whether ``path`` names a video file (by its suffix; the file need not exist)."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def list_images(source: str | Path) -> tuple[Path, list[Path], list[tuple[str, str]]]:
    """The images of a source: ``DIR/images/`` if present, else DIR.

    Returns
    -------
    folder : Path
        The folder the images were listed from.
    files : list of Path
        The regular files (or links to them) with an image suffix, sorted.
    rejected : list of (str, str)
        (path, reason) of the entries with an image suffix that are not readable files: a
        folder named ``x.png``, a broken symbolic link (they are skipped, not read).
    """
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"image folder not found: {source}")
    folder = source / "images" if (source / "images").is_dir() else source
    files, rejected = [], []
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        if p.is_file():
            files.append(p)
        elif p.is_symlink() and not p.exists():
            rejected.append((str(p), "a broken symbolic link"))
        elif p.is_dir():
            rejected.append((str(p), "a folder, not an image file"))
        else:
            rejected.append((str(p), "not a regular file"))
    return folder, files, rejected


def read_grey(data: bytes, path: Path, camera: dict) -> np.ndarray:
    """Decode image bytes to (H, W) uint8 grey; ValueError with the reason on failure."""
    if len(data) == 0:
        raise ValueError("empty file")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError("not a decodable image")
    if img.shape != (camera["height"], camera["width"]):
        raise ValueError(
            f"size {img.shape[1]}x{img.shape[0]} differs from the camera's "
            f"{camera['width']}x{camera['height']}"
        )
    return img


def read_video(path: str | Path) -> Iterator[np.ndarray]:
    """The frames of a video file as (H, W) uint8 grey images, in order (OpenCV's
    ``VideoCapture``).

    Raises
    ------
    FileNotFoundError
        Naming the file, when it does not exist.
    ValueError
        Naming the file, when it cannot be opened or yields no frame.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"video file not found: {path}")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ValueError(f"video {path}: cannot be opened or decoded by OpenCV")
        n = 0
        while True:
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            n += 1
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            yield np.ascontiguousarray(frame)
        if n == 0:
            raise ValueError(f"video {path}: no frame could be decoded")
    finally:
        cap.release()


@dataclass
class SourceImage:
    """One image of a source.

    Attributes
    ----------
    name : str
        Its name in a memory (the file's name, or ``VIDEO-STEM_NNNNNN.png`` for a video frame).
    path : str
        Where it came from: the file, or ``VIDEO#frame=N``.
    index : int
        Its position in the source's sequence (a video's frame number).
    file : Path or None
        The file to read (a folder's image).
    image : ndarray or None
        The decoded (H, W) uint8 grey image as recorded (a video frame, or a folder image
        already read to choose key frames).
    """

    name: str
    path: str
    index: int
    file: Path | None = None
    image: np.ndarray | None = None

    def read_bytes(self) -> bytes:
        """The file's bytes, or a video frame's pixels (what identifies the image)."""
        if self.file is not None:
            return self.file.read_bytes()
        assert self.image is not None
        return self.image.tobytes()

    def decode(self, data: bytes, camera: dict) -> np.ndarray:
        """The recorded (H, W) uint8 grey image (``ValueError`` with the reason when it cannot
        be decoded or is not of the camera's size)."""
        if self.image is not None:
            h, w = self.image.shape
            if (h, w) != (camera["height"], camera["width"]):
                raise ValueError(
                    f"size {w}x{h} differs from the camera's {camera['width']}x{camera['height']}"
                )
            return self.image
        return read_grey(data, Path(self.path), camera)


class ImageSource:
    """An image folder (``DIR/images/`` or DIR, files sorted by name) or a video file.

    Attributes
    ----------
    path : Path
        The folder or video given.
    kind : str
        ``"folder"``, ``"video"`` or ``"bag"`` (a ROS bag's image topic, :mod:`.bag_source`).
    topic : str or None
        A bag's image topic.
    folder : Path
        The folder the images are listed from (a video's own folder).
    rejected : list of (str, str)
        A folder's entries with an image suffix that are not files.
    """

    def __init__(self, path: str | Path, topic: str | None = None) -> None:
        self.path = Path(path)
        self.topic = topic
        self.rejected: list[tuple[str, str]] = []
        self._files: list[Path] = []
        if is_bag(self.path):
            if not topic:
                topics = [t for t, m in bag_topics(self.path).items() if m in IMAGE_TYPES]
                raise ValueError(
                    f"bag {self.path}: give its image topic (--topic; its image topics: "
                    f"{', '.join(sorted(topics)) or 'none'})"
                )
            check_image_topic(self.path, topic)
            self.kind = "bag"
            self.folder = self.path.parent
        elif topic is not None:
            raise ValueError(f"{self.path}: a topic is for a ROS bag, and this is not one")
        elif is_video(self.path) and not self.path.is_dir():
            if not self.path.is_file():
                raise FileNotFoundError(f"video file not found: {self.path}")
            self.kind = "video"
            self.folder = self.path.parent
        else:
            self.kind = "folder"
            self.folder, self._files, self.rejected = list_images(self.path)

    def __repr__(self) -> str:
        return f"ImageSource({self.kind} {self.path})"

    @property
    def _recorded(self) -> bool:
        """Whether the frames come decoded from one recording (a video or a bag)."""
        return self.kind in ("video", "bag")

    @property
    def _what(self) -> str:
        return f"video {self.path}" if self.kind == "video" else f"bag {self.path} {self.topic}"

    def _items(self) -> Iterator[SourceImage]:
        """Every image, in order; a video's frames decoded, a folder's files not read."""
        if self.kind == "folder":
            for i, f in enumerate(self._files):
                yield SourceImage(f.name, str(f), i, file=f)
            return
        stem = self.path.stem
        if self.kind == "bag":
            for i, _, frame in bag_frames(self.path, self.topic or ""):
                yield SourceImage(
                    f"{stem}_{i:06d}.png", f"{self.path}#{self.topic}={i}", i, image=frame
                )
            return
        for i, frame in enumerate(read_video(self.path)):
            yield SourceImage(f"{stem}_{i:06d}.png", f"{self.path}#frame={i}", i, image=frame)

    def images(
        self,
        undistorter: Undistorter,
        *,
        every: int | None = None,
        keyframe_overlap: float | None = None,
        failures: list[tuple[str, str]] | None = None,
    ) -> list[SourceImage]:
        """The images a memory keeps.

        Parameters
        ----------
        undistorter : Undistorter
            The calibration's undistortion (key frames are chosen on undistorted frames).
        every : int, optional
            Keep every ``every``-th image (the first, then one in ``every``).
        keyframe_overlap : float, optional
            In (0, 1): key frames by overlap (see :func:`select_keyframes`). At most one of
            ``every`` and ``keyframe_overlap``; a video with neither uses
            ``DEFAULT_KEYFRAME_OVERLAP``; a folder with neither keeps every image, unread.
        failures : list, optional
            Receives (path, reason) of the folder images that could not be read while choosing
            key frames (they are left out).

        Raises
        ------
        ValueError
            For both options, out-of-range values, or a video whose frames are not of the
            calibration's size (naming the video).
        """
        if every is not None and keyframe_overlap is not None:
            raise ValueError("image source: give either every or keyframe_overlap, not both")
        if every is not None:
            check_int(every, "every", 1)
        if keyframe_overlap is not None:
            check_number(keyframe_overlap, "keyframe_overlap", 0.0, 1.0, above=True)
        if self._recorded and every is None and keyframe_overlap is None:
            keyframe_overlap = DEFAULT_KEYFRAME_OVERLAP
        if keyframe_overlap is None:
            items = self._items()
            if self._recorded:
                items = self._checked(items, undistorter)
            return [im for k, im in enumerate(items) if k % (every or 1) == 0]
        frames = self._undistorted(undistorter, failures)
        return [im for im, _ in select_keyframes(frames, keyframe_overlap)]

    def _checked(self, items: Iterable[SourceImage], undistorter: Undistorter):
        for im in items:
            if im.image is not None:
                undistorter.check_size(im.image, self._what)
            yield im

    def _undistorted(
        self, undistorter: Undistorter, failures: list[tuple[str, str]] | None
    ) -> Iterator[tuple[SourceImage, np.ndarray]]:
        """(image with its recorded pixels loaded, undistorted pixels), unreadable files left
        out (reported in ``failures``)."""
        camera = undistorter.calibration.camera.to_dict()
        for im in self._items():
            if im.image is None:
                try:
                    im.image = im.decode(im.read_bytes(), camera)
                except (OSError, ValueError) as exc:
                    reason = getattr(exc, "strerror", None) or str(exc)
                    if failures is not None:
                        failures.append((im.path, reason))
                    continue
            what = self._what if self._recorded else im.path
            yield im, undistorter.image(im.image, what)

    def frames(self, undistorter: Undistorter) -> Iterator[tuple[SourceImage, np.ndarray]]:
        """Every frame in order, undistorted to the undistorter's pinhole camera (a replay).

        Raises
        ------
        ValueError
            Naming the file (or the video) of a frame that cannot be decoded or is not of the
            calibration's size.
        """
        camera = undistorter.calibration.camera.to_dict()
        for im in self._items():
            if im.image is None:
                try:
                    data = im.read_bytes()
                except OSError as exc:
                    raise ValueError(f"{im.path}: cannot read the file ({exc.strerror})") from None
                try:
                    im.image = im.decode(data, camera)
                except ValueError as exc:
                    raise ValueError(f"{im.path}: {exc}") from None
            what = self._what if self._recorded else im.path
            yield im, undistorter.image(im.image, what)


class OverlapTracker:
    """The overlap of frames with a key frame, from KLT tracks and a homography.

    Parameters
    ----------
    max_points : int
        Corners detected on a key frame (Shi-Tomasi, ``cv2.goodFeaturesToTrack``).
    min_points : int
        Inlier tracks below which the homography is not trusted (overlap 0).
    model : str
        ``"homography"``: the fraction of the frame that the key frame sees through the tracks'
        homography (a planar scene, or a distant one); ``"tracks"``: the fraction of the key
        frame's corners still tracked (any scene: a corridor's walls at every depth, where no
        one homography holds).
    """

    def __init__(
        self, max_points: int = 400, min_points: int = 12, model: str = "homography"
    ) -> None:
        self.max_points = check_int(max_points, "max_points", 4)
        self.min_points = check_int(min_points, "min_points", 4)
        if model not in ("homography", "tracks"):
            raise ValueError(f"overlap model: expected homography or tracks, got {model!r}")
        self.model = model
        self._key_pts = np.zeros((0, 2), np.float32)
        self._pts = self._key_pts
        self._prev: np.ndarray | None = None

    def reset(self, key: np.ndarray) -> bool:
        """Make ``key`` ((H, W) uint8) the key frame; False when it has too few corners."""
        pts = cv2.goodFeaturesToTrack(key, self.max_points, 0.01, 8, blockSize=5)
        self._key_pts = np.zeros((0, 2), np.float32) if pts is None else pts.reshape(-1, 2)
        self._pts = self._key_pts.copy()
        self._prev = key
        self._corners = len(self._key_pts)
        return len(self._key_pts) >= self.min_points

    def update(self, frame: np.ndarray) -> float:
        """Track into ``frame`` and return the fraction of it the key frame sees (0 when the
        tracks are too few for a homography)."""
        if self._prev is None:
            raise ValueError("overlap tracker: reset() it with a key frame first")
        h, w = frame.shape[:2]
        if len(self._pts) >= self.min_points:
            lk = {"winSize": (21, 21), "maxLevel": 3}
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(self._prev, frame, self._pts, None, **lk)
            p0, st0, _ = cv2.calcOpticalFlowPyrLK(frame, self._prev, p1, None, **lk)
            ok = (st1.ravel() == 1) & (st0.ravel() == 1)
            ok &= np.linalg.norm(p0 - self._pts, axis=1) < 1.0
            self._key_pts, self._pts = self._key_pts[ok], p1[ok]
        self._prev = frame
        if len(self._pts) < self.min_points:
            return 0.0
        if self.model == "tracks":
            return len(self._pts) / self._corners
        G, inliers = cv2.findHomography(self._key_pts, self._pts, cv2.RANSAC, 2.0)
        if G is None or int(inliers.sum()) < self.min_points:
            return 0.0
        keep = inliers.ravel() == 1
        self._key_pts, self._pts = self._key_pts[keep], self._pts[keep]
        return homography_overlap(G, w, h)


def select_keyframes(
    frames: Iterable[tuple[SourceImage, np.ndarray]],
    threshold: float,
    tracker: OverlapTracker | None = None,
) -> Iterator[tuple[SourceImage, float]]:
    """Key frames of a sequence: the first frame, then, each time a frame's overlap with the
    last key frame drops below ``threshold``, the frame before it (the last one still above);
    a frame already below it right after a key frame becomes a key frame itself. The last frame
    closes the sequence. Frames with too few corners to track are never key frames.

    Parameters
    ----------
    frames : iterable of (SourceImage, ndarray)
        The images with their undistorted (H, W) uint8 pixels, in order.
    threshold : float
        In (0, 1): the fraction of a frame the last key frame must see.
    tracker : OverlapTracker, optional
        The overlap's measure (default ``OverlapTracker()``).

    Yields
    ------
    (SourceImage, float)
        Each key frame and its measured overlap with the previous key frame (1.0 for the first).
    """
    check_number(threshold, "keyframe_overlap", 0.0, 1.0, above=True)
    tr = tracker or OverlapTracker()
    key = prev = None
    prev_overlap = 1.0
    for im, img in frames:
        if key is None:
            if tr.reset(img):
                key = prev = (im, img)
                prev_overlap = 1.0
                yield im, 1.0
            continue
        ov = tr.update(img)
        if ov >= threshold:
            prev, prev_overlap = (im, img), ov
            continue
        if prev[0] is not key[0] and tr.reset(prev[1]):
            key = prev
            yield key[0], prev_overlap
            ov = tr.update(img)
            if ov >= threshold:
                prev, prev_overlap = (im, img), ov
                continue
        if tr.reset(img):
            key = prev = (im, img)
            yield im, ov
        else:
            key = None
        prev_overlap = 1.0
    if key is not None and prev is not None and prev[0] is not key[0]:
        yield prev[0], prev_overlap
