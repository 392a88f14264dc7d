"""Composition schemes as data: each row is a symmetric product of S2 stages.

    S(sigma) = S2(c_1 sigma) S2(c_2 sigma) ... S2(c_m sigma),   sum c_i = 1,  c_i = c_{m+1-i}

where S2 is the seven-operator leapfrog of the time-transformed Hamiltonian
(``nonschw_ti.flows``). Adding a scheme is adding a row; the kernels unroll the stage list
with ``ti.static`` and every "all schemes" test iterates ``SCHEMES``.
"""
from __future__ import annotations

import dataclasses
import difflib

from .errors import NonschwError

_GAMMA = 1.0 / (2.0 - 2.0 ** (1.0 / 3.0))


@dataclasses.dataclass(frozen=True)
class Scheme:
    """A symmetric composition of S2 with a declared order."""

    name: str
    order: int
    stages: tuple[float, ...]
    citation: str

    def __post_init__(self) -> None:
        if abs(sum(self.stages) - 1.0) > 1e-14:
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
               "Strang/leapfrog splitting; the seven-operator S2 of Zhang et al., Universe 8 (2022)"),
        # FIX of the paper: gamma = 1/(2 - 2^(1/3)), not 1/(1 - 2^(1/3)).
        Scheme("S4", 4, (_GAMMA, 1.0 - 2.0 * _GAMMA, _GAMMA),
               "Yoshida, Phys. Lett. A 150 (1990) 262; Forest & Ruth, Physica D 43 (1990) 105"),
    )
}


def get_scheme(name: str) -> Scheme:
    """The registered scheme called ``name``; unknown names get the nearest valid one."""
    try:
        return SCHEMES[name]
    except KeyError:
        near = difflib.get_close_matches(str(name), list(SCHEMES), n=1, cutoff=0.0)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise NonschwError(f"unknown scheme {name!r}{hint}; registered: {', '.join(SCHEMES)}") from None
