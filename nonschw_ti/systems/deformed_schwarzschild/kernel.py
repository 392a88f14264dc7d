"""The Taichi side of the paper's system (``systems.deformed_schwarzschild``): its seven flows
(``flows.PAPER``), their tangent maps (``tangent.PAPER_TANGENT``) or the alpha-flows
(``sundman.alpha_flows``), composed by ``splitting.make_step``; the error |H + 1/2|; the status
rules of ``flows.classify_step``."""
from ..._taichi import ti
from ...system.contract import KernelSide
from .splitting import make_step as compose_paper
from .flows import PAPER, classify_step, hamiltonian
from .sundman import alpha_flows
from .tangent import PAPER_TANGENT


def make_step(stages, fused: bool, unroll: bool, tangent: bool, alpha: float = 0.0, alpha_path: bool = False):
    """One step of the composition: the paper's flows, or the alpha-flows when alpha != 0 or
    ``alpha_path`` (d tau = (1 + h) r^alpha dw)."""
    if alpha_path or float(alpha) != 0.0:
        flows = alpha_flows(float(alpha), bool(tangent))
    else:
        flows = PAPER_TANGENT if tangent else PAPER
    return compose_paper(flows, stages, fused, unroll)


@ti.func
def energy_error(y: ti.template(), p: ti.template()):
    return ti.abs(hamiltonian(y, p) + 0.5)


KERNEL = KernelSide(make_step=make_step, energy_error=energy_error, classify=classify_step)
