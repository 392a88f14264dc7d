"""The system: parameters and deformation, the Hamiltonian and its constraint, initial
conditions and the per-orbit status codes (plain NumPy; no Taichi)."""
from .hamiltonian import constraint_error, hamiltonian, hamiltonian_gradient, min_time_factor, p_theta_squared
from .initial import initial_states, require_allowed
from .params import (HORIZON, PARAM_NAMES, STATE_NAMES, Params, deformation_problem, deformation_roots,
                     deformation_valid, dh_dr, h)
from .status import NOT_RUN, Status, status_counts

__all__ = ["HORIZON", "NOT_RUN", "PARAM_NAMES", "STATE_NAMES", "Params", "Status", "constraint_error", "deformation_problem",
           "deformation_roots", "deformation_valid", "dh_dr", "h", "hamiltonian", "hamiltonian_gradient",
           "initial_states", "min_time_factor", "p_theta_squared", "require_allowed", "status_counts"]
