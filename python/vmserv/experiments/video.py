"""Video of a run: a frame writer (MP4 through imageio-ffmpeg, GIF when no encoder works) and
the eye-in-hand overlay (tracked points, reprojected points, free area, a text line).

Colours are RGB. Pixels (u, v) are those of the camera image; the overlay scales them to the
size of the drawn frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "GREEN",
    "RED",
    "YELLOW",
    "FrameWriter",
    "draw_eye_in_hand",
    "side_by_side",
]

GREEN = (40, 220, 40)
RED = (235, 40, 40)
YELLOW = (255, 210, 0)


class FrameWriter:
    """Writes RGB frames (H, W, 3) uint8 to an MP4 file, or to a GIF when MP4 fails.

    ``FrameWriter("out/demo.mp4", fps=12)``; :meth:`append` frames of one size; :meth:`close`
    returns the path written (``.gif`` beside the asked path if the fallback was used). The MP4
    is H.264 (yuv420p): frame sides are padded to even numbers.
    """

    def __init__(self, path: str | Path, fps: float = 12.0, *, force_gif: bool = False) -> None:
        self.path = Path(path)
        self.fps = float(fps)
        self.frames_written = 0
        self.fallback_reason: str | None = None
        self._writer: Any = None
        self._gif_frames: list[np.ndarray] | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if force_gif or self.path.suffix.lower() == ".gif":
            self._use_gif("GIF asked for")
        else:
            try:
                import imageio.v2 as iio

                self._writer = iio.get_writer(
                    str(self.path),
                    format="FFMPEG",
                    mode="I",
                    fps=self.fps,
                    codec="libx264",
                    pixelformat="yuv420p",
                    macro_block_size=1,
                    ffmpeg_log_level="error",
                )
            except Exception as exc:  # no ffmpeg binary, no encoder
                self._use_gif(f"MP4 writer unavailable: {exc}")

    def _use_gif(self, reason: str) -> None:
        self.fallback_reason = reason if reason != "GIF asked for" else None
        self._writer = None
        self._gif_frames = []
        self.path = self.path.with_suffix(".gif")

    @staticmethod
    def _even(frame: np.ndarray) -> np.ndarray:
        h, w = frame.shape[:2]
        if h % 2 or w % 2:
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        return frame

    def append(self, frame: np.ndarray) -> None:
        """Add one RGB frame (H, W, 3) uint8 (grey (H, W) is expanded)."""
        f = np.asarray(frame)
        if f.ndim == 2:
            f = np.repeat(f[:, :, None], 3, axis=2)
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"frame must be (H, W, 3) uint8, got {f.shape} {f.dtype}")
        f = np.ascontiguousarray(self._even(f))
        if self._writer is not None:
            try:
                self._writer.append_data(f)
                self.frames_written += 1
                return
            except Exception as exc:
                # ffmpeg starts on the first frame: a failure there falls back to a GIF.
                try:
                    self._writer.close()
                except Exception:
                    pass
                self._writer = None
                if self.frames_written:
                    raise RuntimeError(f"the MP4 encoder failed after frames: {exc}") from exc
                self.path.unlink(missing_ok=True)
                self._use_gif(f"MP4 encoding failed: {exc}")
        assert self._gif_frames is not None
        self._gif_frames.append(f)
        self.frames_written += 1

    def close(self) -> Path:
        """Finish the file; returns its path."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        elif self._gif_frames is not None:
            import imageio.v2 as iio

            if self._gif_frames:
                iio.mimsave(str(self.path), self._gif_frames, duration=1.0 / self.fps, loop=0)
            self._gif_frames = None
        return self.path

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _scaled(uv: np.ndarray | None, sx: float, sy: float) -> np.ndarray:
    if uv is None:
        return np.zeros((0, 2))
    a = np.asarray(uv, dtype=float).reshape(-1, 2)
    a = a[np.isfinite(a).all(axis=1)]
    return a * [sx, sy]


def draw_eye_in_hand(
    image: np.ndarray,
    *,
    tracked: np.ndarray | None = None,
    reprojected: np.ndarray | None = None,
    free_area: tuple[float, float, float, float] | None = None,
    text: str | list[str] = "",
    size: tuple[int, int] = (320, 240),
    margin: float = 0.0,
) -> np.ndarray:
    """The eye-in-hand frame (size[1], size[0], 3) uint8 RGB with the controller's state drawn.

    Parameters
    ----------
    image : (H, W) uint8 grey (or (H, W, 3) RGB) camera image
    tracked : (N, 2) pixels (u, v) of the tracked points, drawn as green dots
    reprojected : (M, 2) pixels of reprojected, not yet visible points, drawn as red dots
        (points outside the drawn frame are clipped)
    free_area : (u_min, v_min, u_max, v_max) pixels, drawn as a yellow rectangle
    text : a line (or lines) written at the top left, white on a dark band
    size : (width, height) of the frame drawn
    margin : a dark border around the camera image, as a fraction of the image's size on each
        side, where points outside the camera's field of view (reprojected points of the next
        images) show; 0: the image fills the frame
    """
    import cv2

    img = np.asarray(image)
    h0, w0 = img.shape[:2]
    rgb = np.repeat(img[:, :, None], 3, axis=2) if img.ndim == 2 else img[..., :3]
    w, h = size
    iw, ih = int(round(w / (1 + 2 * margin))), int(round(h / (1 + 2 * margin)))
    ox, oy = (w - iw) // 2, (h - ih) // 2
    frame = np.full((h, w, 3), 35, np.uint8)
    frame[oy : oy + ih, ox : ox + iw] = cv2.resize(rgb, (iw, ih), interpolation=cv2.INTER_AREA)
    sx, sy = iw / w0, ih / h0
    shift = 2  # sub-pixel drawing: coordinates in 1/4 pixel

    def q(p: np.ndarray) -> tuple[int, int]:
        return int(round((p[0] + ox) * 4)), int(round((p[1] + oy) * 4))

    if margin > 0:
        cv2.rectangle(frame, (ox - 1, oy - 1), (ox + iw, oy + ih), (200, 200, 200), 1)

    if free_area is not None:
        a = np.array(free_area, dtype=float) * [sx, sy, sx, sy]
        cv2.rectangle(frame, q(a[:2]), q(a[2:]), YELLOW, 1, cv2.LINE_AA, shift)
    rep = _scaled(reprojected, sx, sy)
    inside = (
        (rep[:, 0] > -ox - 2) & (rep[:, 0] < w - ox + 2) & (rep[:, 1] > -oy - 2)
        & (rep[:, 1] < h - oy + 2)
    )  # fmt: skip
    for p in rep[inside]:
        cv2.circle(frame, q(p), 4, RED, -1, cv2.LINE_AA, shift)
    for p in _scaled(tracked, sx, sy):
        cv2.circle(frame, q(p), 5, GREEN, -1, cv2.LINE_AA, shift)
    lines = [text] if isinstance(text, str) else list(text)
    lines = [t for t in lines if t]
    if lines:
        band = 12 * len(lines) + 4
        frame[:band] = (frame[:band].astype(np.float32) * 0.35).astype(np.uint8)
        for k, t in enumerate(lines):
            cv2.putText(
                frame, t, (4, 12 + 12 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1,
                cv2.LINE_AA,
            )  # fmt: skip
    return frame


def side_by_side(*frames: np.ndarray, gap: int = 4) -> np.ndarray:
    """Frames (H, W_i, 3) uint8 of one height joined left to right with a dark gap."""
    if not frames:
        raise ValueError("side_by_side needs at least one frame")
    h = frames[0].shape[0]
    if any(f.shape[0] != h for f in frames):
        raise ValueError("side_by_side: frames must share one height")
    parts: list[np.ndarray] = []
    for k, f in enumerate(frames):
        if k:
            parts.append(np.full((h, gap, 3), 20, np.uint8))
        parts.append(np.asarray(f, dtype=np.uint8))
    return np.ascontiguousarray(np.hstack(parts))
