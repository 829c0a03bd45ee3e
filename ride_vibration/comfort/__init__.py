"""Ride comfort: EN 12299 / ISO 2631 weightings, Cc_z, N_MV,z, Sperling Wz and classes."""

from ride_vibration.comfort.classes import en12299_class, sperling_class
from ride_vibration.comfort.monitor import ComfortMonitor, ComfortSnapshot, ComfortUpdate
from ride_vibration.comfort.report import ComfortReport, comfort_report
from ride_vibration.comfort.sperling import SPERLING_METHODS, sperling_tone_wz
from ride_vibration.comfort.weighting import (WEIGHTINGS, weighting_design, weighting_filter,
                                              weighting_response)

__all__ = [
    'ComfortMonitor', 'ComfortReport', 'ComfortSnapshot', 'ComfortUpdate', 'SPERLING_METHODS',
    'WEIGHTINGS', 'comfort_report', 'en12299_class', 'sperling_class', 'sperling_tone_wz',
    'weighting_design', 'weighting_filter', 'weighting_response',
]
