"""The birds of the paper's video analysis: Table I and the aggregates of Sec. III-A.

Source: "A study into the kinematic and the dynamics of tail-supported climbing in robotics and
birds", Sec. II-A-1 (Table I, "Birds used for video analysis") and Sec. III-A (results), with the
reading guide docs/paper.md ("birds (13 jumps, 8 birds)"). The bracketed numbers
are the paper's reference numbers for the video and for the mass.

Notes on Table I as printed:
- The "Number of jumps" column sums to 14, while the numbering column (1, 2-5, 6, 7-9, 10, ...,
  13) and the text give 13 jumps of 8 birds; row 6 (pileated woodpecker [28]) prints 2 jumps
  but is numbered as one. Both are kept: ``n_jumps`` as printed, ``numbers`` as numbered.
- Row 11 (spotted woodpecker [32]) prints its mass reference as "[?]".
- "Bill-tip length" is the bill-tip-to-tail-tip length used to scale the videos (Sec. II-A-2).
  Norberg's treecreeper has a single value (12 cm), stored as the range [0.12, 0.12].
These are literature values for the paper's videos; no bird measurement is invented here.
"""

from __future__ import annotations

from dataclasses import dataclass

G = 9.81  # m s^-2, docs/paper.md "Model decisions"


@dataclass(frozen=True)
class BirdRow:
    """One row of Table I (SI units)."""

    numbers: str  # jump numbers as printed in the first column
    species: str
    n_jumps: int  # "Number of jumps" as printed
    fps: float  # Hz
    length_m: tuple[float, float]  # bill tip to tail tip, min and max (m)
    mass_kg: tuple[float, float]  # min and max (kg)
    video_ref: str
    mass_ref: str


TABLE_I: tuple[BirdRow, ...] = (
    BirdRow("1", "Hairy woodpecker", 1, 30.0, (0.18, 0.26), (0.040, 0.095), "[24]", "[25]"),
    BirdRow("2-5", "Pileated woodpecker", 4, 30.0, (0.40, 0.49), (0.250, 0.350), "[26]", "[27]"),
    BirdRow("6", "Pileated woodpecker", 2, 30.0, (0.40, 0.49), (0.250, 0.350), "[28]", "[27]"),
    BirdRow("7-9", "Pileated woodpecker", 3, 30.0, (0.40, 0.49), (0.250, 0.350), "[29]", "[27]"),
    BirdRow("10", "Brown creeper", 1, 50.0, (0.12, 0.14), (0.005, 0.010), "[30]", "[31]"),
    BirdRow("11", "Spotted woodpecker", 1, 30.0, (0.22, 0.23), (0.070, 0.090), "[32]", "[?]"),
    BirdRow("12", "Treecreeper Norberg", 1, 80.0, (0.12, 0.12), (0.009, 0.009), "[6]", "[6]"),
    BirdRow("13", "Spotted woodpecker", 1, 400.0, (0.22, 0.23), (0.070, 0.090), "[23]", "[32]"),
)

#: Aggregates the paper reports for its 13 jumps (Sec. III-A, Fig. 3-4; docs/paper.md).
REPORTED = {
    "n_jumps": 13,
    "n_birds": 8,
    "flight_start_fraction_mean": 0.52,  # floating phase starts on average at 52 % of the stride
    "flight_end_fraction_mean": 0.81,  # ... and ends at 81 %
    "peak_pitch_deg_mean": 15.0,  # average pitch, head towards the trunk, peaks at about 15 deg
    "all_under_ballistic_limit": True,  # Fig. 4
    "fastest_mean_velocity_m_s": 1.4,  # pileated woodpecker 1
    "fastest_species": "Pileated woodpecker",
    # Norberg's treecreeper [6], the model's nominal task (Sec. II-D)
    "treecreeper_jump_height_m": 0.066,
    "treecreeper_jump_time_s": 0.1375,
    "treecreeper_flight_fraction": 0.36,  # docs/paper.md, nominal trajectory row
}

#: Body semi-axes over the bill-tip-to-tail length: Table II's treecreeper body (a = 7 mm,
#: b = 15 mm) over its 12 cm length (Table I). Used when a sidecar gives no ellipse size.
SEMI_AXES_PER_LENGTH = (0.007 / 0.12, 0.015 / 0.12)


def _key(name: str) -> str:
    return " ".join(name.lower().replace("_", " ").replace("-", " ").split())


_ALIASES = {"treecreeper": "treecreeper norberg", "norberg treecreeper": "treecreeper norberg",
            "great spotted woodpecker": "spotted woodpecker"}


def species_names() -> list[str]:
    """The distinct species names of Table I."""
    return sorted({r.species for r in TABLE_I})


def species_info(name: str) -> BirdRow | None:
    """The first Table I row of ``name`` (case, ``-`` and ``_`` ignored), or None."""
    k = _key(name)
    k = _ALIASES.get(k, k)
    for r in TABLE_I:
        if _key(r.species) == k:
            return r
    return None
