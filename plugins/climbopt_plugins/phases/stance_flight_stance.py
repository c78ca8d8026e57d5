"""Phase sequence ``stance-flight-stance`` (Sec. II-C-3): push (every contact group held: foot
pinned, tail tip sliding), flight (no contact, eq. 7), landing (every group again, after the
plastic impact of eq. 14).

Option ``liftoff``: how the push ends. ``"zero"`` (default, the paper's "at lift off the contact
forces become zero", Sec. II-C-3): every contact force zero at the push's last node. ``"free"``:
the forces there only within their bounds, so that the contacts may break while loaded (the
paper does not say whether its lift-off condition was imposed or observed; docs/paper.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from climbopt import hookimpl
from climbopt.plugin.interfaces import PhaseDef, PhaseSequence


@dataclass(frozen=True)
class StanceFlightStanceOptions:
    #: "zero": every contact force zero at lift-off; "free": only within its bounds there
    liftoff: Literal["zero", "free"] = "zero"


class StanceFlightStance(PhaseSequence):
    __doc__ = __doc__
    name = "stance-flight-stance"
    Options = StanceFlightStanceOptions

    def phases(self):
        return (PhaseDef("push", ("all",), liftoff=self.options.liftoff), PhaseDef("flight", ()),
                PhaseDef("landing", ("all",)))


@hookimpl
def climbopt_phase_sequences():
    return [StanceFlightStance]
