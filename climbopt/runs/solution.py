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

    def save(self, folder) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {k: (np.asarray(v).astype(str) if np.asarray(v).dtype.kind in "OU" else v)
                  for k, v in self.arrays.items()}
        np.savez_compressed(folder / "solution.npz", **arrays)
        (folder / "summary.json").write_text(json.dumps(_jsonable(self.summary), indent=2))
        return folder

    @classmethod
    def load(cls, folder) -> Solution:
        folder = Path(folder)
        with np.load(folder / "solution.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        ver = int(arrays.get("schema_version", -1))
        if ver != SCHEMA_VERSION:
            raise ValueError(f"{folder}/solution.npz has schema_version {ver}; this climbopt "
                             f"reads {SCHEMA_VERSION}")
        summary = {}
        if (folder / "summary.json").is_file():
            summary = json.loads((folder / "summary.json").read_text())
        return cls(arrays, summary)
