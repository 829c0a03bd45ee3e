"""Exceptions that every entry point turns into one clear line for the user."""


class RideVibrationError(ValueError):
    """Bad input to ride_vibration: a message meant for the user, not a traceback."""


class ParameterError(RideVibrationError):
    """A vehicle parameter file or value is missing, unknown, non-finite or out of range."""


class LimitError(RideVibrationError):
    """A request that would need more memory or time than a named limit allows."""
