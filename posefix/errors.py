"""Errors posefix raises: each message says what is wrong and how to fix it."""


class PosefixError(Exception):
    """Base class of every error posefix raises on purpose."""


class PosefixInputError(PosefixError, ValueError):
    """The caller's data, file or argument cannot be used as given."""


class PosefixWeightsError(PosefixError):
    """A weights file or its configuration cannot be loaded safely."""


class PosefixModelError(PosefixError):
    """A model or stage produced an unusable result (NaN or Inf, a wrong shape) from valid input."""
