"""Exceptions raised at the Python boundary (kernels only set status codes)."""


class NonschwError(ValueError):
    """Bad input or an impossible request; the message is one line naming the bad value."""


class ForbiddenOrbitError(NonschwError):
    """A single orbit was asked for whose initial condition is outside the allowed region."""


class DeformationError(NonschwError):
    """The deformation makes 1 + h(r) vanish (or turn negative) outside the horizon."""
