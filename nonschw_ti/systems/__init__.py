"""The shipped systems, one folder each: ``deformed_schwarzschild`` (the paper's metric, the
default), ``henon_heiles`` and ``reissner_nordstrom``. A folder's ``__init__`` holds the system's
``System`` row and its NumPy side (no Taichi); its ``kernel`` module holds the Taichi side
(``KernelSide``), imported only when a kernel is built. The contract and the registry are
``nonschw_ti.system.contract``."""
