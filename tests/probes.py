"""Probe kernels: one sub-flow, or one whole step, applied with or without its tangent map to a
batch of states (N, 5) and K deviation vectors each (N, 4K) - for the finite-difference Jacobian
tests and the test that K vectors move as K single ones."""

from nonschw_ti._taichi import ti
from nonschw_ti.errors import NonschwError
from nonschw_ti.systems.deformed_schwarzschild.splitting import FlowSet, make_step
from nonschw_ti.systems.deformed_schwarzschild.flows import PAPER, vec5, vec7
from nonschw_ti.integrators.schemes import Scheme
from nonschw_ti.systems.deformed_schwarzschild.sundman import alpha_flows
from nonschw_ti.systems.deformed_schwarzschild.tangent import PAPER_TANGENT
from nonschw_ti.engine import runtime

#: What ``probe_kernel`` can apply: the sub-flows A..G, D..G fused, or a whole step of a scheme.
PROBE_FLOWS = ("A", "B", "C", "D", "E", "F", "G", "DG", "step")
_ANGULAR = {"D": 0, "E": 1, "F": 2, "G": 3}

_cache: dict = {}
runtime.on_reset(_cache.clear)


def _operation(flows: FlowSet, name: str, scheme: Scheme | None, fused: bool):
    """The ti.func f(y, v, p, s) that ``name`` denotes in ``flows``."""
    if name == "step":
        return make_step(flows, scheme.stages, fused)
    if name in _ANGULAR:
        return flows.angular[_ANGULAR[name]]
    return {"A": flows.kick, "B": flows.drift, "C": flows.radial, "DG": flows.angular_all}[name]


def _probe_from(plain, tangent, vectors: int):
    vecs = ti.types.vector(4 * vectors, ti.f64)

    @ti.kernel
    def probe(state: ti.types.ndarray(dtype=ti.f64, ndim=2), vec: ti.types.ndarray(dtype=ti.f64, ndim=2),
              params: ti.types.ndarray(dtype=ti.f64, ndim=2), s: ti.f64, with_tangent: ti.i32):
        for i in range(state.shape[0]):
            y = vec5(0.0)
            for c in ti.static(range(5)):
                y[c] = state[i, c]
            v = vecs(0.0)
            for c in ti.static(range(4 * vectors)):
                v[c] = vec[i, c]
            p = vec7(0.0)
            for c in ti.static(range(7)):
                p[c] = params[i, c]
            if with_tangent:
                tangent(y, v, p, s)
            else:
                plain(y, v, p, s)
            for c in ti.static(range(5)):
                state[i, c] = y[c]
            for c in ti.static(range(4 * vectors)):
                vec[i, c] = v[c]
    return probe


def probe_kernel(name: str, scheme: Scheme | None = None, fused: bool = False, alpha: float | None = None,
                 vectors: int = 1):
    """``probe(state, vec, params, s, with_tangent)``: applies the sub-flow ``name`` (one of
    ``PROBE_FLOWS``; "step" needs a ``scheme``) of the paper's flows, or of the alpha-flows when
    ``alpha`` is given, updating state (N, 5) and, with the tangent map, the ``vectors`` deviation
    vectors of each orbit, vec (N, 4 * vectors), in place."""
    if name not in PROBE_FLOWS:
        raise NonschwError(f"unknown probe {name!r}; allowed: {', '.join(PROBE_FLOWS)}")
    if name == "step" and scheme is None:
        raise NonschwError("probe 'step' needs a scheme")
    key = (name, scheme.stages if scheme is not None else None, bool(fused), alpha, int(vectors))
    if key not in _cache:
        plain, tangent = (PAPER, PAPER_TANGENT) if alpha is None else (alpha_flows(float(alpha), False),
                                                                        alpha_flows(float(alpha), True))
        _cache[key] = _probe_from(_operation(plain, name, scheme, fused), _operation(tangent, name, scheme, fused),
                                  int(vectors))
    return _cache[key]
