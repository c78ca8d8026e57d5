"""The track format (docs/birds.md; docs/birds.md), loading,
validation and a converter from two-point tracker exports.

A track is ``NAME.csv`` with the columns ``frame, x_px, y_px, phi_deg, foot_contact,
tail_contact``: the video frame number (integers, increasing), the centre of the ellipse fitted
on the bird's body in image pixels (x to the right, **y down**, as video tools give them), the
angle of the ellipse's long axis in degrees (from the image's +x axis, positive clockwise on the
screen, i.e. towards +y_px as OpenCV reports it; ``"phi_positive": "counterclockwise"`` in the
sidecar flips it, as ImageJ reports it), and 0/1 flags for the feet and the tail touching the
trunk. One track holds one stride, from the last frame at rest before the jump to the first
frame at rest after it (Sec. II-A-2).

``NAME.json`` beside it holds ``species`` (a Table I species), ``fps`` (Hz), ``length_px``
(bill tip to tail tip in the image), ``length_m`` ([min, max], Table I; defaults to the
species' Table I range) and ``trunk_side`` (``"left"`` or ``"right"`` of the bird in the
image). Optional: ``mass_kg`` ([min, max]; defaults to Table I, required for a species not in
Table I), ``semi_axes_px`` ([a, b], the fitted ellipse's semi-axes; default from the
treecreeper's body, ``dataset.SEMI_AXES_PER_LENGTH``), ``phi_positive``, ``synthetic`` (bool),
``note``.

Every problem raises :class:`climbopt.errors.SpecError` naming the file and the field.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from climbopt.birds.dataset import species_info
from climbopt.errors import SpecError

COLUMNS = ("frame", "x_px", "y_px", "phi_deg", "foot_contact", "tail_contact")
MIN_FRAMES = 5


@dataclass
class Track:
    """One validated track in image units (pixels, degrees, frames)."""

    name: str
    path: Path
    species: str
    fps: float
    length_px: float
    length_m: tuple[float, float]
    mass_kg: tuple[float, float]
    trunk_side: str
    semi_axes_px: tuple[float, float] | None
    phi_sign: float  # +1: phi_deg positive clockwise on screen (towards +y_px); -1: the reverse
    frame: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    phi_deg: np.ndarray
    foot_contact: np.ndarray
    tail_contact: np.ndarray
    n_filled: int = 0  # frames missing from the CSV and filled by linear interpolation
    synthetic: bool = False

    @property
    def n_frames(self) -> int:
        return len(self.frame)


def _num(meta: dict[str, Any], key: str, where: str, positive: bool = True) -> float:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{where}:{key}", f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise SpecError(f"{where}:{key}", f"must be > 0, got {v!r}")
    return float(v)


def _range(meta: dict[str, Any], key: str, where: str, default) -> tuple[float, float]:
    v = meta.get(key, default)
    if v is None:
        raise SpecError(f"{where}:{key}", "missing (a [min, max] pair is required for a species "
                        "not in Table I)")
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v]
    ok = (isinstance(v, (list, tuple)) and len(v) == 2
          and all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v))
    if not ok or not all(math.isfinite(a) and a > 0 for a in v) or v[0] > v[1]:
        raise SpecError(f"{where}:{key}", f"must be [min, max] with 0 < min <= max, got {v!r}")
    return float(v[0]), float(v[1])


def read_sidecar(json_path: Path) -> dict[str, Any]:
    """The validated sidecar of a track as a dict of SI values."""
    where = str(json_path)
    if not json_path.is_file():
        raise SpecError(where, "missing sidecar: every NAME.csv needs NAME.json beside it "
                        "(species, fps, length_px, length_m, trunk_side)")
    try:
        meta = json.loads(json_path.read_text())
    except (OSError, ValueError) as exc:
        raise SpecError(where, f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise SpecError(where, "must be a JSON object")
    species = meta.get("species")
    if not isinstance(species, str) or not species.strip():
        raise SpecError(f"{where}:species", f"must be a species name, got {species!r}")
    row = species_info(species)
    if row is None and "mass_kg" not in meta:
        raise SpecError(f"{where}:species", f"unknown species {species!r}: not in Table I "
                        "(see climbopt.birds.dataset); give mass_kg and length_m to use it")
    out: dict[str, Any] = {"species": row.species if row else species.strip()}
    out["fps"] = _num(meta, "fps", where)
    out["length_px"] = _num(meta, "length_px", where)
    out["length_m"] = _range(meta, "length_m", where, row.length_m if row else None)
    out["mass_kg"] = _range(meta, "mass_kg", where, row.mass_kg if row else None)
    side = meta.get("trunk_side")
    if side not in ("left", "right"):
        raise SpecError(f"{where}:trunk_side", f"must be 'left' or 'right', got {side!r}")
    out["trunk_side"] = side
    sa = meta.get("semi_axes_px")
    out["semi_axes_px"] = None if sa is None else _range(
        {"semi_axes_px": sorted(sa) if isinstance(sa, list) else sa}, "semi_axes_px", where, None)
    pos = meta.get("phi_positive", "clockwise")
    if pos not in ("clockwise", "counterclockwise"):
        raise SpecError(f"{where}:phi_positive",
                        f"must be 'clockwise' or 'counterclockwise', got {pos!r}")
    out["phi_sign"] = 1.0 if pos == "clockwise" else -1.0
    out["synthetic"] = bool(meta.get("synthetic", False))
    return out


def _read_csv(csv_path: Path) -> dict[str, np.ndarray]:
    where = str(csv_path)
    if not csv_path.is_file():
        raise SpecError(where, "no such track file")
    try:
        with csv_path.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(where, f"cannot read: {exc}") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise SpecError(where, "empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise SpecError(f"{where}:{missing[0]}", f"missing column(s) {missing}; the header "
                        f"must hold {list(COLUMNS)}")
    idx = {c: header.index(c) for c in COLUMNS}
    data = {c: np.empty(len(rows) - 1) for c in COLUMNS}
    for i, r in enumerate(rows[1:]):
        for c, j in idx.items():
            s = r[j].strip() if j < len(r) else ""
            try:
                v = float(s)
            except ValueError:
                raise SpecError(f"{where}:{c}", f"row {i + 2}: not a number: {s!r}") from None
            if not math.isfinite(v):
                raise SpecError(f"{where}:{c}", f"row {i + 2}: not finite: {s!r}")
            data[c][i] = v
    n = len(rows) - 1
    if n < MIN_FRAMES:
        raise SpecError(f"{where}:frame", f"{n} rows; a stride needs at least {MIN_FRAMES}")
    fr = data["frame"]
    if np.any(fr != np.round(fr)):
        raise SpecError(f"{where}:frame", "frame numbers must be integers")
    if np.any(np.diff(fr) <= 0):
        raise SpecError(f"{where}:frame", "frame numbers must increase strictly")
    for c in ("foot_contact", "tail_contact"):
        if not np.all(np.isin(data[c], (0.0, 1.0))):
            raise SpecError(f"{where}:{c}", "must be 0 or 1 in every row")
    return data


def load_track(csv_path: str | Path) -> Track:
    """Read and validate ``NAME.csv`` and its sidecar ``NAME.json``.

    Frames missing from the CSV (gaps in ``frame``) are filled by linear interpolation of the
    pose and by the previous frame's contact flags; ``Track.n_filled`` counts them.
    """
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise SpecError(str(csv_path), "no such track file")
    meta = read_sidecar(csv_path.with_suffix(".json"))
    d = _read_csv(csv_path)
    fr = d["frame"].astype(int)
    full = np.arange(fr[0], fr[-1] + 1)
    n_filled = len(full) - len(fr)
    if n_filled:
        k = np.searchsorted(fr, full, side="right") - 1
        d = {"frame": full.astype(float),
             **{c: np.interp(full, fr, d[c]) for c in ("x_px", "y_px", "phi_deg")},
             **{c: d[c][k] for c in ("foot_contact", "tail_contact")}}
    return Track(name=csv_path.stem, path=csv_path, species=meta["species"], fps=meta["fps"],
                 length_px=meta["length_px"], length_m=meta["length_m"],
                 mass_kg=meta["mass_kg"], trunk_side=meta["trunk_side"],
                 semi_axes_px=meta["semi_axes_px"], phi_sign=meta["phi_sign"],
                 frame=d["frame"].astype(int), x_px=d["x_px"], y_px=d["y_px"],
                 phi_deg=d["phi_deg"], foot_contact=d["foot_contact"].astype(int),
                 tail_contact=d["tail_contact"].astype(int), n_filled=n_filled,
                 synthetic=meta["synthetic"])


def load_tracks(paths) -> list[Track]:
    """Load and validate every track before anything is computed or written."""
    tracks = [load_track(p) for p in paths]
    names = [t.name for t in tracks]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SpecError("TRACKS", f"track names must be unique (file stems), repeated: {dup}")
    return tracks


def write_track(csv_path: str | Path, frame, x_px, y_px, phi_deg, foot_contact, tail_contact,
                sidecar: dict[str, Any]) -> Path:
    """Write ``NAME.csv`` and ``NAME.json`` in the track format."""
    csv_path = Path(csv_path)
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for row in zip(frame, x_px, y_px, phi_deg, foot_contact, tail_contact):
            w.writerow([int(row[0]), f"{row[1]:.6f}", f"{row[2]:.6f}", f"{row[3]:.6f}",
                        int(row[4]), int(row[5])])
    csv_path.with_suffix(".json").write_text(json.dumps(sidecar, indent=2) + "\n")
    return csv_path


def _airborne(frames: np.ndarray, span: tuple[int, int] | None) -> np.ndarray:
    if span is None:
        return np.ones(len(frames), dtype=int)
    return np.where((frames >= span[0]) & (frames < span[1]), 0, 1)


def convert_two_point(src: str | Path, dst_csv: str | Path, sidecar: dict[str, Any],
                      head: tuple[str, str] = ("pt1_cam1_X", "pt1_cam1_Y"),
                      tail: tuple[str, str] = ("pt2_cam1_X", "pt2_cam1_Y"),
                      y_up: bool = True, image_height_px: float | None = None,
                      first_frame: int = 1, foot_airborne: tuple[int, int] | None = None,
                      tail_airborne: tuple[int, int] | None = None) -> Path:
    """Convert a two-point tracker export (for example DLTdv's ``*xypts.csv``: one row per frame,
    columns ``pt1_cam1_X, pt1_cam1_Y, pt2_cam1_X, ...``) into the track format.

    The two points are the ends of the body's long axis (head end and tail end); the ellipse
    centre is their midpoint and ``phi_deg`` the angle of tail -> head. Tools with y up (DLTdv
    counts y from the image's bottom) need ``image_height_px`` to flip to y down. Rows with an
    empty or NaN coordinate are dropped (filled again by interpolation on loading). Contacts are
    given as ``[first, end)`` frame spans without contact; None means in contact throughout.
    ``sidecar`` is written as ``NAME.json`` (species, fps, length_px, length_m, trunk_side).
    """
    src = Path(src)
    with src.open(newline="") as f:
        rows = list(csv.DictReader(f))
    cols = [*head, *tail]
    if not rows or any(c not in rows[0] for c in cols):
        raise SpecError(f"{src}:{cols}", f"columns {cols} not all in the header")
    if y_up and image_height_px is None:
        raise SpecError(f"{src}:image_height_px", "needed to turn y-up coordinates into y-down")
    fr, pts = [], []
    for i, r in enumerate(rows):
        try:
            v = [float(r[c]) for c in cols]
        except (TypeError, ValueError):
            continue
        if all(math.isfinite(a) for a in v):
            fr.append(first_frame + i)
            pts.append(v)
    if len(pts) < MIN_FRAMES:
        raise SpecError(str(src), f"only {len(pts)} frames with both points tracked")
    p = np.array(pts)
    if y_up:
        p[:, [1, 3]] = float(image_height_px) - p[:, [1, 3]]
    frames = np.array(fr)
    cx, cy = 0.5 * (p[:, 0] + p[:, 2]), 0.5 * (p[:, 1] + p[:, 3])
    phi = np.degrees(np.arctan2(p[:, 1] - p[:, 3], p[:, 0] - p[:, 2]))  # y-down: clockwise
    return write_track(dst_csv, frames, cx, cy, phi, _airborne(frames, foot_airborne),
                       _airborne(frames, tail_airborne), {**sidecar, "phi_positive": "clockwise"})
