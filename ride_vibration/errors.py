"""Exceptions that every entry point turns into one clear line for the user."""


class RideVibrationError(ValueError):
    """Bad input to ride_vibration: a message meant for the user, not a traceback."""


class ParameterError(RideVibrationError):
    """A vehicle parameter file or value is missing, unknown, non-finite or out of range."""
