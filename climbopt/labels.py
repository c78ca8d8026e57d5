"""Words and units for figures: readable joint names and axis labels of spec fields.

``joint_label("alpha_A", labels)`` -> ``"hip A"``: the words a morphology gives its joints
(``Morphology.joint_labels``, kept on the model as ``Model.joint_labels`` and in a run's
summary as ``joint_labels``), else the coordinate's name in words (``alpha_E`` -> ``joint E``,
``theta_wing`` -> ``theta wing``); nothing here knows a morphology. ``axis_label(key)`` gives an
axis label with its unit and the factor from SI to that unit (``task.jump_height`` ->
``("jump height (mm)", 1e3)``); ``metric_label`` does the same for summary figures (``cot`` ->
``CoT``). Unknown keys fall back to their last part in words, with the unit a morphology
parameter declares when one is given.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

#: spec field -> (words, unit, factor from SI)
FIELDS = {
    "task.jump_height": ("jump height", "mm", 1e3),
    "task.stride_time": ("stride time", "ms", 1e3),
    "limits.torque_max": ("torque limit", "N m", 1.0),
    "limits.power_max": ("power limit per actuator", "W", 1.0),
    "phases.segments": ("segments per phase", "", 1.0),
    "morphology.params.r": ("damping r", "N m s/rad", 1.0),
    "morphology.params.g": ("gravity g", "m/s^2", 1.0),
    "morphology.params.l_tail": ("tail length", "mm", 1e3),
    "morphology.params.l_leg": ("leg segment length", "mm", 1e3),
    "morphology.params.m_body": ("body mass", "g", 1e3),
    "morphology.params.m_tail": ("tail mass", "g", 1e3),
    "morphology.params.m_leg": ("leg segment mass", "g", 1e3),
    "transcription.degree": ("collocation degree", "", 1.0),
}

METRICS = {
    "cot": ("CoT", ""), "objective": ("objective", ""), "iterations": ("IPOPT iterations", ""),
    "solve_seconds": ("solve time", "s"), "peak_torque": ("peak torque", "N m"),
    "peak_power": ("peak power", "W"), "flight_fraction": ("flight fraction", ""),
}


def joint_label(name: str, labels: Mapping[str, str] | None = None) -> str:
    """A coordinate's name in words: the morphology's own (``labels[name]``: ``alpha_A`` ->
    ``hip A``), else ``alpha_X`` -> ``joint X`` and underscores as spaces."""
    if labels and labels.get(name):
        return str(labels[name])
    prefix, _, rest = str(name).partition("_")
    if prefix == "alpha" and rest:
        return f"joint {rest}"
    return str(name).replace("_", " ")


def work_shares(summary: Mapping[str, Any], sep: str = "  ") -> str:
    """``hip A 0.58  knee B 0.36  tail C 0.06``: a summary's work fractions per joint, named
    by its ``joint_labels``."""
    labels = summary.get("joint_labels") or {}
    return sep.join(f"{joint_label(k, labels)} {v:.2f}"
                    for k, v in (summary.get("work_fraction") or {}).items())


def axis_label(key: str, unit: str | None = None) -> tuple[str, float]:
    """(label with unit, factor from SI) for a spec field such as ``task.jump_height``."""
    if key in FIELDS:
        words, u, f = FIELDS[key]
    else:
        words, u, f = key.rsplit(".", 1)[-1].replace("_", " "), unit or "", 1.0
    return (f"{words} ({u})" if u else words), f


def metric_label(metric: str) -> str:
    words, unit = METRICS.get(metric, (metric.replace("_", " "), ""))
    return f"{words} ({unit})" if unit else words


def spans_decades(values: Sequence[float]) -> bool:
    """True when the positive ``values`` span a factor of 10 or more (use a log axis)."""
    v = [float(x) for x in values if isinstance(x, (int, float)) and math.isfinite(x)]
    return bool(v) and min(v) > 0 and max(v) / min(v) >= 10
