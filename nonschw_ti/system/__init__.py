"""What every system shares: the contract and the registry (``contract``) and the per-orbit
status codes (``status``); plain NumPy, no Taichi. The systems themselves are folders of
``nonschw_ti.systems``."""
from .status import NOT_RUN, Status, status_counts

__all__ = ["NOT_RUN", "Status", "status_counts"]
