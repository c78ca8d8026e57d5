"""The solution of a run and its files (README, "Files of a run").

``solution.npz`` holds plain arrays only (read back with ``allow_pickle=False``):
schema_version, coordinates, actuated, t, q, qd, phase, t_seg, seg_phase, tau, lam, lam_names,
phase_names, and the NLP's own vectors (nlp_x, nlp_lam_x, nlp_lam_g) for warm starts.
A node is a segment boundary; every phase lists its own first and last node, so the impact
instant appears twice (pre-impact as the flight's last node, post-impact as the landing's first).
``summary.json`` holds the figures (see README, "What the summary means").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 1

#: summary figures that are values of a solution. ``summary.json`` keeps them for every run (the
#: solver's last iterate, the console says so); a study's table (sweep.csv, compare.csv, the
#: report's) leaves them empty for a run that did not end optimal: a failed solve's last
#: iterate has zero torques, and CoT 0 reads as a value. Figures of the solve itself
#: (iterations, times, max_violation) stay.
SOLUTION_ONLY = ("cot", "objective", "work", "work_fraction", "work_total", "flight_fraction",
                 "liftoff_dx", "peak_torque", "peak_power", "peak_power_resim",
                 "resim_error_m", "resim_error_rad", "resim_error_rate", "final_pose_error",
                 "impact_error", "stride_time", "velocity")


def solution_figure(summary: dict[str, Any], key: str) -> Any:
    """``summary[key]`` (``"work_fraction.alpha_A"``: a table's entry), or None when it is
    missing or a solution figure (:data:`SOLUTION_ONLY`) of a run that did not end optimal."""
    head, _, entry = key.partition(".")
    if head in SOLUTION_ONLY and summary.get("status") != "optimal":
        return None
    v = summary.get(head)
    return (v.get(entry) if isinstance(v, dict) else None) if entry else v


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return None if np.isnan(x) else (1e308 if x > 0 else -1e308)
    return x


@dataclass
class Solution:
    arrays: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def status(self) -> str:
        return self.summary.get("status", "failed")

    @property
    def cot(self) -> float:
        return float(self.summary.get("cot", np.nan))

    def phase_nodes(self, k: int) -> np.ndarray:
        return np.where(self.arrays["phase"] == k)[0]

    def save(self, folder, summary: bool = True) -> Path:
        """Write solution.npz (and summary.json), each to a temporary name renamed onto it."""
        from climbopt.runs.files import atomic, write_json

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        if self.arrays:
            arrays = {k: (np.asarray(v).astype(str) if np.asarray(v).dtype.kind in "OU" else v)
                      for k, v in self.arrays.items()}
            with atomic(folder / "solution.npz") as tmp:
                with open(tmp, "wb") as f:
                    np.savez_compressed(f, **arrays)
        if summary:
            write_json(folder / "summary.json", _jsonable(self.summary))
        return folder

    @classmethod
    def load(cls, folder) -> Solution:
        """A saved solution (plain arrays of this schema version); a ValueError says what is
        wrong. :func:`check_arrays` checks the arrays a warm start reads."""
        import zipfile

        folder = Path(folder)
        try:
            with np.load(folder / "solution.npz", allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{folder}/solution.npz is not a readable solution file "
                             f"({type(exc).__name__}: {exc})") from None
        check_version(arrays, f"{folder}/solution.npz")
        summary = {}
        if (folder / "summary.json").is_file():
            try:
                summary = json.loads((folder / "summary.json").read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"{folder}/summary.json is not JSON ({exc})") from None
            if not isinstance(summary, dict):
                raise ValueError(f"{folder}/summary.json is not a JSON object")
        return cls(arrays, summary)


#: the arrays a saved solution must hold, and their number of dimensions
_SHAPES = {"t": 1, "q": 2, "qd": 2, "phase": 1, "t_seg": 1, "seg_phase": 1, "tau": 2,
           "coordinates": 1, "actuated": 1, "phase_names": 1}
_NAMES = ("coordinates", "actuated", "phase_names", "lam_names")


def check_version(arrays: dict[str, np.ndarray], where: str) -> None:
    """Raise a ValueError unless ``arrays`` carry this climbopt's ``schema_version``."""
    v = arrays.get("schema_version")
    try:
        ver = int(v) if v is not None and np.size(v) == 1 else -1
    except (TypeError, ValueError):
        ver = -1
    if ver != SCHEMA_VERSION:
        raise ValueError(f"{where} has schema_version {ver if v is not None else 'none'}; this "
                         f"climbopt reads {SCHEMA_VERSION}")


def check_arrays(arrays: dict[str, np.ndarray], where: str) -> None:
    """Raise a ValueError unless ``arrays`` are a solution of this schema: the version, every
    array present with its dimensions, names as strings, numbers finite, shapes consistent."""
    check_version(arrays, where)
    for k, nd in _SHAPES.items():
        if k not in arrays:
            raise ValueError(f"{where} lacks the array {k!r}")
        a = arrays[k]
        if a.ndim != nd:
            raise ValueError(f"{where}: {k!r} has {a.ndim} dimensions; expected {nd}")
        if k in _NAMES:
            if a.dtype.kind != "U":
                raise ValueError(f"{where}: {k!r} must hold names (strings)")
        elif a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
            raise ValueError(f"{where}: {k!r} must hold finite numbers")
    for k in ("nlp_x", "nlp_lam_x", "nlp_lam_g"):
        if k in arrays and (arrays[k].dtype.kind not in "iuf"
                            or not np.all(np.isfinite(arrays[k]))):
            raise ValueError(f"{where}: {k!r} must hold finite numbers")
    n, nq = len(arrays["coordinates"]), len(arrays["t"])
    ns = len(arrays["t_seg"])
    for k, shape in (("q", (nq, n)), ("qd", (nq, n)), ("phase", (nq,)),
                     ("seg_phase", (ns,)), ("tau", (ns, len(arrays["actuated"])))):
        if arrays[k].shape != shape:
            raise ValueError(f"{where}: {k!r} has shape {arrays[k].shape}; expected {shape}")
    npn = len(arrays["phase_names"])
    for k in ("phase", "seg_phase"):
        if arrays[k].size and (arrays[k].min() < 0 or arrays[k].max() >= npn):
            raise ValueError(f"{where}: {k!r} names phases outside 0..{npn - 1}")
