"""
State space of the vehicle-track model: exact discretisation, streaming and block runs.

Each 10-DOF system (eqs 14-33) becomes ẋ = A x + B u, x = [p, ṗ], with u the four axle
irregularities η₁…η₄ (eq 2 order, axle 1 leading) mapped to the system inputs by eqs 36-37.
Excitation enters only through k_H·η (model-notes), so the matrices do not depend on speed:
speed only changes where the track is sampled. The outputs are the dynamic vertical carbody
accelerations at the centre, above the front and above the rear bogie (eqs 43, 44), m/s².

The wheel-rail contact puts modes near 45 Hz and 500 Hz, so explicit integration is unstable
at practical steps: discretisation is exact, by the matrix exponential of [[A, B], [0, 0]]
(zero-order hold on η over each step), stable at any step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
import scipy.signal

from ride_vibration.errors import RideVibrationError
from ride_vibration.model.assembly import Subsystem, antisymmetric_system, symmetric_system
from ride_vibration.model import coupled
from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.points import (ANTISYMMETRIC_INPUTS, SYMMETRIC_INPUTS, point_positions,
                                         point_weights)
from ride_vibration.params import POINTS, VehicleParams

__all__ = ['POINTS', 'ContinuousModel', 'DiscreteModel', 'continuous_model', 'discretise',
           'StreamingStepper', 'BlockSimulator']

N_INPUTS = 4
N_OUTPUTS = len(POINTS)
#: A state decaying without input reaches subnormal floats after ~10⁶ steps, where every
#: product runs several times slower; below this it is zero to any physical purpose (m, m/s).
NEGLIGIBLE = 1e-200
FLUSH_EVERY = 4096


def _flush_negligible(x: np.ndarray) -> None:
    """Set state entries below :data:`NEGLIGIBLE` to zero, in place."""
    x[np.abs(x) < NEGLIGIBLE] = 0.0


@dataclasses.dataclass(frozen=True)
class ContinuousModel:
    """ẋ = A x + B u, y = C x + D u: 40 states (both systems), 44 if the bogies differ."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


@dataclasses.dataclass(frozen=True)
class DiscreteModel:
    """x[k+1] = Ad x[k] + Bd u[k], y[k] = C x[k] + D u[k], ZOH on u, step ``dt`` s."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float


def _subsystem_model(system: Subsystem, inputs: np.ndarray,
                     weights: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return A, B (on the four axle inputs), C, D of one system's carbody accelerations."""
    n = system.size
    A, B_system = system.first_order()
    B = B_system @ inputs
    # p̈ = A[n:] x + B[n:] u; the points read p̈₁, p̈₂ with the weights of eq 41.
    C = weights @ A[n:n + 2]
    D = weights @ B[n:n + 2]
    return A, B, C, D


def continuous_model(params: VehicleParams) -> ContinuousModel:
    """
    Return the continuous model: symmetric states first, then antisymmetric.

    Bogies that differ (``params.is_symmetric`` false) couple the two systems: the model is
    then the 44-state assembly of ``coupled.py``, whose first 40 states mean the same.
    """
    if not params.is_symmetric:
        A, B = coupled.first_order(params)
        C, D = coupled.output_rows(params, A, B, point_positions(params))
        return ContinuousModel(A, B, C, D)
    modes = carbody_modes(params)
    w_sym, w_anti = point_weights(params, modes, point_positions(params))
    parts = [_subsystem_model(symmetric_system(params), SYMMETRIC_INPUTS, w_sym),
             _subsystem_model(antisymmetric_system(params), ANTISYMMETRIC_INPUTS, w_anti)]
    A = scipy.linalg.block_diag(parts[0][0], parts[1][0])
    B = np.vstack([parts[0][1], parts[1][1]])
    C = np.hstack([parts[0][2], parts[1][2]])
    D = parts[0][3] + parts[1][3]
    return ContinuousModel(A, B, C, D)


def discretise(model: ContinuousModel, dt: float) -> DiscreteModel:
    """
    Return the exact ZOH discretisation: expm([[A, B], [0, 0]]·dt) = [[Ad, Bd], [0, I]].

    scipy.signal.cont2discrete's 'zoh' computes exactly that matrix exponential.
    """
    if not np.isfinite(dt) or dt <= 0:
        raise RideVibrationError(f'time step must be finite and positive, got {dt}')
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), dt,
                                                 method='zoh')
    return DiscreteModel(Ad, Bd, model.C, model.D, dt)


def _discrete(params: VehicleParams, dt: float) -> DiscreteModel:
    return discretise(continuous_model(params), dt)


def _check_inputs(eta: np.ndarray) -> np.ndarray:
    eta = np.asarray(eta, dtype=float)
    if eta.ndim != 2 or eta.shape[1] != N_INPUTS:
        raise RideVibrationError(f'axle inputs must be shaped (n, 4), got {eta.shape}')
    return eta


class StreamingStepper:
    """
    One exact step at a time, state kept: the node's real-time path.

    ``step`` returns the accelerations of the state before the step (y[k] = C x[k] + D u[k])
    and then advances x. Changing damping re-discretises and keeps the physical state
    x = [p, ṗ], so the response continues without a jump.
    """

    def __init__(self, params: VehicleParams, dt: float) -> None:
        self._dt = float(dt)
        self._v = np.zeros(N_INPUTS)   # [x; u], x the physical state, sized by _configure
        self._steps = 0
        self._configure(params)

    def _configure(self, params: VehicleParams) -> None:
        model = _discrete(params, self._dt)
        n = model.Ad.shape[0]
        if n + N_INPUTS != self._v.size:
            # Decoupled (40) and coupled (44) states share their first 40 entries; eq 34's
            # four, never excited, start from rest or are dropped.
            x = np.zeros(n + N_INPUTS)
            keep = min(n, self._v.size - N_INPUTS)
            x[:keep] = self._v[:keep]
            self._v = x
        self._params = params
        self._model = model
        # One product [[Ad, Bd], [C, D]]·[x; u] gives the next state and this output.
        self._G = np.block([[model.Ad, model.Bd], [model.C, model.D]])
        self._n = model.Ad.shape[0]
        self._out = np.empty(self._G.shape[0])

    @property
    def params(self) -> VehicleParams:
        """Return the parameters of the current discretisation."""
        return self._params

    @property
    def dt(self) -> float:
        """Model time step, s."""
        return self._dt

    @property
    def model(self) -> DiscreteModel:
        """Return the current discrete model."""
        return self._model

    @property
    def state(self) -> np.ndarray:
        """Return a copy of the physical state x = [p⁺, ṗ⁺, p⁻, ṗ⁻] (+ eq 34's if coupled)."""
        return self._v[:self._n].copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        if value.shape != (self._n,) or not np.all(np.isfinite(value)):
            raise RideVibrationError(f'state must be ({self._n},) and finite')
        self._v[:self._n] = value

    def step(self, eta: np.ndarray) -> np.ndarray:
        """Advance one step with the axle irregularities ``eta`` (4,), m; return y (3,)."""
        self._v[self._n:] = eta
        np.dot(self._G, self._v, out=self._out)
        self._v[:self._n] = self._out[:self._n]
        self._steps += 1
        if self._steps % FLUSH_EVERY == 0:
            _flush_negligible(self._v)
        return self._out[self._n:].copy()

    def step_block(self, eta: np.ndarray) -> np.ndarray:
        """Advance len(eta) steps, (n, 4) in, (n, 3) out: the same arithmetic as ``step``."""
        eta = _check_inputs(eta)
        out = np.empty((len(eta), N_OUTPUTS))
        for k, u in enumerate(eta):
            out[k] = self.step(u)
        return out

    def set_damping(self, zeta_b: float, zeta_c: float) -> None:
        """Re-discretise with new damping ratios (eq 46), keeping the physical state."""
        self._configure(self._params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c))

    def reset(self) -> None:
        """Return to rest (zero state)."""
        self._v[:] = 0.0


class BlockSimulator:
    """
    Long records, vectorised: the discrete recursion lifted to blocks of N steps.

    Over a block, x[k+n] = Adⁿ x[k] + Σ_{j<n} Ad^(n−1−j) Bd u[k+j], so the outputs of every
    block are two matrix products (one with the block's start state, one with its inputs)
    and the start states follow x[b+1] = Ad^N x[b] + R u_b, the only sequential part, N
    times shorter than the record. Real arithmetic and BLAS throughout, exact to rounding
    (no eigendecomposition), state carried between calls so a record may come in pieces.
    """

    def __init__(self, params: VehicleParams, dt: float, block: int = 64) -> None:
        model = _discrete(params, dt)
        n, m = model.Bd.shape
        powers = [np.eye(n)]
        for _ in range(block):
            powers.append(model.Ad @ powers[-1])
        # Row n of the output map: C Adⁿ (start state) and [C Ad^(n−1−j) Bd]_j (inputs).
        self._O = np.vstack([model.C @ power for power in powers[:block]])
        impulse = [model.C @ power @ model.Bd for power in powers[:block - 1]]
        T = np.zeros((N_OUTPUTS * block, m * block))
        for row in range(block):
            T[row * N_OUTPUTS:(row + 1) * N_OUTPUTS, row * m:(row + 1) * m] = model.D
            for col in range(row):
                T[row * N_OUTPUTS:(row + 1) * N_OUTPUTS, col * m:(col + 1) * m] = \
                    impulse[row - 1 - col]
        self._T = T
        # R = [Ad^(N−1) Bd, …, Ad Bd, Bd]: a block's inputs moved to the next start state.
        self._R = np.hstack([powers[block - 1 - j] @ model.Bd for j in range(block)])
        self._powers = powers
        self._block = block
        self._x = np.zeros(n)
        self.params, self.dt, self.model = params, float(dt), model

    @property
    def state(self) -> np.ndarray:
        """Return the physical state x carried to the next sample."""
        return self._x.copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self._x = np.asarray(value, dtype=float).copy()

    def run(self, eta: np.ndarray) -> np.ndarray:
        """Simulate the axle inputs ``eta`` (n, 4), m; return accelerations (n, 3), m/s²."""
        eta = _check_inputs(eta)
        N, m = self._block, N_INPUTS
        whole = len(eta) // N * N
        out = np.empty((len(eta), N_OUTPUTS))
        if whole:
            U = eta[:whole].reshape(-1, N * m)                 # one block per row
            starts = np.empty((len(U), len(self._x)))
            drive = U @ self._R.T
            phi = self._powers[N]
            x = self._x
            for b in range(len(U)):
                starts[b] = x
                x = phi @ x + drive[b]
                if b % max(1, FLUSH_EVERY // N) == 0:
                    _flush_negligible(x)
            self._x = x
            out[:whole] = (starts @ self._O.T + U @ self._T.T).reshape(-1, N_OUTPUTS)
        rest = len(eta) - whole
        if rest:
            u = eta[whole:].reshape(-1)
            out[whole:] = (self._O[:N_OUTPUTS * rest] @ self._x
                           + self._T[:N_OUTPUTS * rest, :m * rest] @ u).reshape(-1, N_OUTPUTS)
            self._x = self._powers[rest] @ self._x + self._R[:, m * (N - rest):] @ u
        return out

    def reset(self) -> None:
        """Return to rest (zero state)."""
        self._x[:] = 0.0
