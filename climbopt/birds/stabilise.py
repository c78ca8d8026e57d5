"""Video stabilisation (paper Sec. II-A-2), with OpenCV instead of MATLAB's toolbox.

The paper stabilises each video so that the background is static (no zoom, rotation or
translation: a similarity transform): feature points are detected in a chosen background region
of the first frame with the minimum eigenvalue algorithm, tracked through the following frames,
and from the matches between the first and each following frame a geometric transform is
estimated and applied. Here:

1. ``cv2.goodFeaturesToTrack`` (Shi-Tomasi, the minimum eigenvalue criterion) inside ``roi``
   (x, y, w, h in pixels of the first frame; default the whole frame);
2. pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``) from frame to frame, so each point
   keeps its position in the first frame; lost points are dropped;
3. ``cv2.estimateAffinePartial2D`` (rotation, uniform scale, translation; RANSAC) from the
   points in frame k to the same points in the first frame;
4. ``cv2.warpAffine`` of frame k with that transform; the stabilised frames go to a video
   (``cv2.VideoWriter``, codec ``mp4v`` for .mp4, ``MJPG`` for .avi).

Track the bird on the stabilised video; positions then share the first frame's image axes.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from climbopt.errors import SpecError

MIN_POINTS = 6


def _cv2():
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise SpecError("--stabilise", "needs OpenCV: pip install opencv-python-headless") from exc
    return cv2


def _gray(cv2, frame: np.ndarray) -> np.ndarray:
    return frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)


def similarity_params(m: np.ndarray) -> tuple[float, float, float, float]:
    """(scale, angle in deg, tx, ty) of a 2x3 similarity matrix."""
    s = math.hypot(m[0, 0], m[1, 0])
    return s, math.degrees(math.atan2(m[1, 0], m[0, 0])), float(m[0, 2]), float(m[1, 2])


def estimate_transforms(frames: Iterable[np.ndarray],
                        roi: tuple[int, int, int, int] | None = None,
                        max_corners: int = 200, quality: float = 0.01,
                        min_distance: int = 4) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Yield (frame, M) per frame, M the 2x3 similarity that maps the frame onto the first
    (the first frame's M is the identity)."""
    cv2 = _cv2()
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise SpecError("--stabilise", "the video has no frames") from None
    g0 = _gray(cv2, first)
    mask = np.zeros_like(g0, dtype=np.uint8)
    if roi is None:
        mask[:] = 255
    else:
        x, y, w, h = (int(v) for v in roi)
        if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > g0.shape[1] or y + h > g0.shape[0]:
            raise SpecError("--roi", f"{roi} is not inside the {g0.shape[1]}x{g0.shape[0]} frame")
        mask[y:y + h, x:x + w] = 255
    p0 = cv2.goodFeaturesToTrack(g0, max_corners, quality, min_distance, mask=mask)
    if p0 is None or len(p0) < MIN_POINTS:
        raise SpecError("--roi", "too few corner features in the background region; choose a "
                        "larger or more textured region")
    ref = p0.reshape(-1, 2).astype(np.float32)
    cur = p0.astype(np.float32)
    prev = g0
    yield first, np.eye(2, 3)
    lk = {"winSize": (15, 15), "maxLevel": 3,
          "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
    for k, frame in enumerate(it, start=1):
        g = _gray(cv2, frame)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, g, cur, None, **lk)
        ok = st.reshape(-1) == 1
        ref, cur, prev = ref[ok], nxt[ok], g
        if len(ref) < MIN_POINTS:
            raise SpecError("--stabilise", f"lost the background features at frame {k}")
        m, _ = cv2.estimateAffinePartial2D(cur.reshape(-1, 2), ref, method=cv2.RANSAC,
                                           ransacReprojThreshold=2.0)
        if m is None:
            raise SpecError("--stabilise", f"no similarity transform found at frame {k}")
        yield frame, m


def read_video(path: str | Path) -> Iterator[np.ndarray]:
    """The frames of a video file (BGR)."""
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SpecError("--stabilise", f"cannot open video {str(path)!r}")
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield frame
    finally:
        cap.release()


def video_fps(path: str | Path) -> float:
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(path))
    fps = cap.get(cv2.CAP_PROP_FPS) if cap.isOpened() else 0.0
    cap.release()
    return float(fps) if fps and fps > 0 else 30.0


def check_video(path: str | Path) -> None:
    """Raise SpecError unless ``path`` is a readable video with at least one frame."""
    if not Path(path).is_file():
        raise SpecError("--stabilise", f"no such video {str(path)!r}")
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(path))
    ok = cap.isOpened() and cap.read()[0]
    cap.release()
    if not ok:
        raise SpecError("--stabilise", f"cannot read a frame of {str(path)!r}")


def stabilise_video(src: str | Path, dst: str | Path,
                    roi: tuple[int, int, int, int] | None = None,
                    fps: float | None = None) -> dict[str, float]:
    """Stabilise ``src`` into ``dst`` and write ``dst``'s transforms beside it as
    ``<dst stem>_transforms.csv`` (frame, scale, angle_deg, tx_px, ty_px: the map of each
    frame onto the first). Returns a few figures of the correction."""
    cv2 = _cv2()
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    fourcc = cv2.VideoWriter_fourcc(*("MJPG" if dst.suffix.lower() == ".avi" else "mp4v"))
    fps = fps or video_fps(src)
    writer = None
    rows = []
    try:
        for k, (frame, m) in enumerate(estimate_transforms(read_video(src), roi)):
            h, w = frame.shape[:2]
            if writer is None:
                writer = cv2.VideoWriter(str(dst), fourcc, fps, (w, h))
                if not writer.isOpened():
                    raise SpecError("--stabilise", f"cannot write video {str(dst)!r}")
            writer.write(cv2.warpAffine(frame, m, (w, h), flags=cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REPLICATE))
            rows.append((k, *similarity_params(m)))
    finally:
        if writer is not None:
            writer.release()
    with dst.with_name(dst.stem + "_transforms.csv").open("w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["frame", "scale", "angle_deg", "tx_px", "ty_px"])
        wr.writerows([[r[0], *(f"{v:.6g}" for v in r[1:])] for r in rows])
    arr = np.array([r[1:] for r in rows])
    return {"n_frames": float(len(rows)), "max_shift_px": float(np.hypot(arr[:, 2],
                                                                         arr[:, 3]).max()),
            "max_angle_deg": float(np.abs(arr[:, 1]).max()),
            "max_scale_change": float(np.abs(arr[:, 0] - 1).max())}
