"""Composition schemes as data: each row is a symmetric product of S2 stages.

    S(sigma) = S2(c_1 sigma) S2(c_2 sigma) ... S2(c_m sigma),   sum c_i = 1,  c_i = c_{m+1-i}

where S2 is the seven-operator leapfrog of the time-transformed Hamiltonian
(the metric's ``flows``). Adding a scheme is adding a row; the kernels unroll the stage list
with ``ti.static`` and every "all schemes" test iterates ``SCHEMES``.
"""
from __future__ import annotations

import dataclasses
import math

from ..errors import NonschwError, did_you_mean

_GAMMA = 1.0 / (2.0 - 2.0 ** (1.0 / 3.0))
_P_SUZUKI = 1.0 / (4.0 - 4.0 ** (1.0 / 3.0))


def _symmetric(outer: tuple, centre) -> tuple:
    """Stages outer[0], ..., outer[-1], centre, outer[-1], ..., outer[0]; with centre=None the
    centre weight is 1 - 2 sum(outer), making the weights sum to one exactly."""
    if centre is None:
        centre = 1.0 - 2.0 * math.fsum(outer)
    stages = tuple(outer) + (centre,) + tuple(reversed(outer))
    return stages


@dataclasses.dataclass(frozen=True)
class Scheme:
    """A symmetric composition of S2 with a declared order."""

    name: str
    order: int
    stages: tuple[float, ...]
    citation: str

    def __post_init__(self) -> None:
        if abs(math.fsum(self.stages) - 1.0) > 1e-14:
            raise ValueError(f"scheme {self.name}: stages sum to {sum(self.stages)!r}, not 1")
        if any(abs(a - b) > 1e-15 for a, b in zip(self.stages, reversed(self.stages))):
            raise ValueError(f"scheme {self.name}: stages are not symmetric")

    @property
    def n_stages(self) -> int:
        return len(self.stages)


SCHEMES: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme("S2", 2, (1.0,),
               "Strang/leapfrog splitting; the seven-operator S2 of Zhang et al., Universe 7, 488 (2021)"),
        # FIX of the paper: gamma = 1/(2 - 2^(1/3)), not 1/(1 - 2^(1/3)).
        Scheme("S4", 4, (_GAMMA, 1.0 - 2.0 * _GAMMA, _GAMMA),
               "Yoshida, Phys. Lett. A 150 (1990) 262; Forest & Ruth, Physica D 43 (1990) 105"),
        # five stages p, p, 1 - 4p, p, p with p = 1/(4 - 4^(1/3)): all sub-steps smaller than
        # Yoshida's (no stage of |c| > 1), a much smaller error constant for 5/3 of the cost.
        Scheme("S4-Suzuki", 4, (_P_SUZUKI, _P_SUZUKI, 1.0 - 4.0 * _P_SUZUKI, _P_SUZUKI, _P_SUZUKI),
               "Suzuki, Phys. Lett. A 146 (1990) 319"),
        # Yoshida's sixth-order solution A (7 stages)
        Scheme("S6-Yoshida", 6, _symmetric((0.784513610477560, 0.235573213359357, -1.17767998417887),
                                           centre=None),
               "Yoshida, Phys. Lett. A 150 (1990) 262, Table 1, solution A"),
        # Kahan & Li: sixth order with nine stages (6s9) and eighth order with 17 (8s17)
        Scheme("S6-KahanLi", 6, _symmetric((0.39216144400731413927925056, 0.33259913678935943859974864,
                                            -0.70624617255763935980996482, 0.08221359629355080023149045),
                                           centre=0.79854399093482996339895035),
               "Kahan & Li, Math. Comp. 66 (1997) 1089, method 6s9"),
        Scheme("S8-KahanLi", 8, _symmetric((0.13020248308889008087881763, 0.56116298177510838456196441,
                                            -0.38947496264484728640807860, 0.15884190655515560089621075,
                                            -0.39590389413323757733623154, 0.18453964097831570709183254,
                                            0.25837438768632204729397911, 0.29501172360931029887096624),
                                           centre=-0.60550853383003451169892108),
               "Kahan & Li, Math. Comp. 66 (1997) 1089, method 8s17"),
    )
}


def get_scheme(name: str) -> Scheme:
    """The registered scheme called ``name``; unknown names get the nearest valid one."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise NonschwError(f"unknown scheme {name!r}{did_you_mean(name, SCHEMES)}; registered: {', '.join(SCHEMES)}") from None
