"""``nonschw-ti bench``: what the kernels cost and what they buy, one module per purpose.

- ``rates``: orbit-steps/s of the kernel variants (the Fig. 6a orbits, S4, sigma = 4), the lane
  sweep, and an end-to-end scan's share of time in its kernels;
- ``accuracy``: max |H + 1/2| per scheme and step (alpha = 0, 1, 3/2), the FLI classification of
  fig06a quick per (scheme, step), and that scan at alpha = 0 against alpha = 3/2;
- ``compile``: cold and warm compile time of each kernel variant, in fresh processes;
- ``baseline``: the C baseline script, and our one-thread rates over its figures;
- ``peer``: ours against a peer (heyoka) on the fig06a quick points;
- ``heyoka``: the heyoka peer itself (Taichi-free; ``python -m nonschw_ti.bench.heyoka``);
- ``startup``: ``bench --startup``, the cost of fresh commands with a cold and a warm cache;
- ``maps``: ``bench --map``, the refined against the dense ``map_Q_k0``, and the atlas;
- ``trust``: ``bench --trust``, what checkpoints and ``extend`` cost on the full Fig. 6a scan;
- ``report``: the machine, the targets and the text table of a result;
- ``suite``: ``run_bench``, the parts above run into one result.

The entry points the CLI uses are the names below, imported on first use (as the package root's
are), so that importing ``nonschw_ti.bench.heyoka`` (heyoka's worker processes do) does not
import Taichi.
"""
from typing import TYPE_CHECKING

from .._lazy import lazy_names

if TYPE_CHECKING:  # the same names for static tools
    from .heyoka import PEERS
    from .maps import format_map_bench, run_map_bench
    from .report import format_table
    from .startup import format_startup, run_startup
    from .suite import run_bench
    from .trust import format_trust_bench, run_trust_bench

__getattr__, __dir__, _names = lazy_names(__name__, __file__)
__all__ = [*_names]  # noqa: PLE0604 (the names of the TYPE_CHECKING block, as strings)
