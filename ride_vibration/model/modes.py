"""Natural frequencies and mode shapes, each mode named by where its kinetic energy is."""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from ride_vibration.model.assembly import (ROW_SCALE, Subsystem, antisymmetric_system,
                                           decoupled_system, symmetric_system)
from ride_vibration.params import VehicleParams

#: Body groups of the p-coordinates (indices into p₁…p₁₀) and the mode name when a group
#: holds the largest share of the kinetic energy, per system. The rigid carbody coordinate
#: p₁ and the bending coordinate p₂ are separate groups: that is what tells the low bounce
#: (pitch) from the bending mode. Bogies and wheelsets move longitudinally together (bogie
#: forward, on k_xc) or against each other (on k_xb): one group, told apart by phase.
_GROUPS = (
    ('carbody rigid', (0,)),
    ('carbody bending', (1,)),
    ('bogie vertical', (2,)),
    ('bogie pitch', (3,)),
    ('longitudinal', (4, 7)),
    ('wheelset vertical', (5, 6)),
    ('rail', (8, 9)),
)
_BOGIE_X, _WHEELSET_X = 4, 7
_NAMES = {
    'symmetric': {
        'carbody rigid': 'low (carbody) bounce',
        'carbody bending': 'carbody symmetric bending',
        'bogie vertical': 'high (bogie) bounce',
        'bogie pitch': 'bogie pitch',
        'wheelset vertical': 'wheelsets on track',
        'rail': 'rail on track',
    },
    'antisymmetric': {
        'carbody rigid': 'low (carbody) pitch',
        'carbody bending': 'carbody antisymmetric bending',
        'bogie vertical': 'bogie antisymmetric bounce',
        'bogie pitch': 'high (bogie) pitch',
        'wheelset vertical': 'wheelsets on track',
        'rail': 'rail on track',
    },
}


@dataclasses.dataclass(frozen=True)
class Mode:
    """One undamped natural mode."""

    system: str                 #: 'symmetric', 'antisymmetric' or 'decoupled'
    name: str
    frequency_hz: float
    shape: np.ndarray           #: p-coordinate mode shape (empty for the decoupled mode)
    energy: dict[str, float]    #: kinetic-energy share of each body group (sums to 1)


def system_modes(system: Subsystem) -> list[Mode]:
    """Solve K φ = ω² M φ for one system and name each mode by its kinetic energy."""
    # S·M and S·K are the physically scaled, symmetric matrices (assembly.ROW_SCALE).
    mass = ROW_SCALE[:, None] * system.M
    stiffness = ROW_SCALE[:, None] * system.K
    eigenvalues, shapes = scipy.linalg.eigh(stiffness, mass)
    modes = []
    for omega2, shape in zip(eigenvalues, shapes.T):
        kinetic = np.diag(mass) * shape ** 2
        kinetic = kinetic / kinetic.sum()
        energy = {group: float(kinetic[list(idx)].sum()) for group, idx in _GROUPS}
        dominant = max(energy, key=energy.get)
        if dominant == 'longitudinal':
            in_phase = shape[_BOGIE_X] * shape[_WHEELSET_X] > 0
            name = 'bogie forward' if in_phase else 'bogie against wheelsets (longitudinal)'
        else:
            name = _NAMES[system.name][dominant]
        modes.append(Mode(system.name, name,
                          float(np.sqrt(max(omega2, 0.0)) / (2 * np.pi)), shape, energy))
    return modes


def natural_modes(params: VehicleParams) -> list[Mode]:
    """Return every undamped mode: both 10-DOF systems and eq 34, sorted by frequency."""
    undamped = params.undamped()
    modes = system_modes(symmetric_system(undamped)) + system_modes(
        antisymmetric_system(undamped))
    eq34 = decoupled_system(undamped)
    modes += [Mode('decoupled', f'{bogie} bogie wheelsets against each other (eq 34)',
                   eq34.frequency_hz, np.zeros(0), {'longitudinal': 1.0})
              for bogie in ('front', 'rear')]
    return sorted(modes, key=lambda mode: mode.frequency_hz)
