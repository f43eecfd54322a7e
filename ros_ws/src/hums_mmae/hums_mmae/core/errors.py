"""Named exceptions of the MMAE core.

All input-validation errors derive from ``ValueError`` (so callers that only know the
standard library still catch them) and from ``MMAEError`` (so callers can catch every
error raised by this package with one clause).
"""


class MMAEError(Exception):
    """Base class of every error raised by the hums_mmae core."""


class DimensionError(MMAEError, ValueError):
    """An array has the wrong number of axes or a shape inconsistent with the others."""


class NotPositiveDefiniteError(MMAEError, ValueError):
    """A covariance that must be symmetric positive (semi-)definite is not."""


class ParameterError(MMAEError, ValueError):
    """A scalar parameter or option is out of its allowed range or not finite."""


class ConvergenceError(MMAEError, RuntimeError):
    """An iteration (periodic Riccati solution) did not converge within its budget."""
