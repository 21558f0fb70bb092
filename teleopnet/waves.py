"""The normalised scattering transformation (13) and its power identity.

``s⁺ = (τ_s + b q̇_s)/√(2b)``, ``s⁻ = (τ_s − b q̇_s)/√(2b)``, so that the power entering the port is
``τ_sᵀq̇_s = ½(|s⁺|² − |s⁻|²)``. ``b > 0`` is the virtual wave impedance (N·m·s/rad).
"""

from __future__ import annotations

import math

import numpy as np

from teleopnet.packet import Vec


def encode(tau_s: Vec, dq_s: Vec, b: float) -> tuple[Vec, Vec]:
    """(13): (τ_s, q̇_s) → (s⁺, s⁻)."""
    k = 1.0 / math.sqrt(2.0 * b)
    return (tau_s + b * dq_s) * k, (tau_s - b * dq_s) * k


def decode(s_plus: Vec, s_minus: Vec, b: float) -> tuple[Vec, Vec]:
    """Inverse of (13): (s⁺, s⁻) → (τ_s, q̇_s)."""
    return math.sqrt(b / 2.0) * (s_plus + s_minus), (s_plus - s_minus) / math.sqrt(2.0 * b)


def wave_power(s_plus: Vec, s_minus: Vec) -> float:
    """Power into the port, ½(|s⁺|² − |s⁻|²) = τ_sᵀq̇_s."""
    return 0.5 * (float(np.dot(s_plus, s_plus)) - float(np.dot(s_minus, s_minus)))
