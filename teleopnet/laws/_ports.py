"""The two scattering terminations shared by the wave laws (§4): each solves the wave equation
(13) together with its own controller for the unknown port variable, in closed form.

Sampling: solved algebraically at each tick with the newest received wave (already scaled by γ
for the variable-delay laws, (24)); the integrator ``q̃ = ∫(q̇ − q̇_s)`` is forward Euler at the
tick (the value used at ``t_k`` integrates up to ``t_k``).

With ``K = 0`` (the tracking laws' D coupling (23), adaptive scattering) q̃ enters nowhere, so it is
neither integrated nor multiplied in: the K q̃ terms would add ±0 to the same numbers (the golden
lockstep runs, ``tests/test_bench_golden.py``, are unchanged), and the step is ~40 % cheaper.

Compiled twin: ``_solve`` is the reference of each termination's algebra; ``_ports_c.c`` repeats
its element-wise operations in C, in the same order (the same bits: ``tests/test_native_ports.py``),
and runs instead when it was built, ~0.4 µs a step against ~3.7 µs of NumPy calls on 2- and
6-vectors (``TELEOPNET_NATIVE=0``, or an input it does not take, runs ``_solve``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from teleopnet.native import extension
from teleopnet.packet import Vec


class _Termination:
    """What both terminations share: the state, and a step that runs the C twin of ``_solve``
    (``_twin``: ``_C.local`` or ``_C.remote``, set below; a class attribute, so never pickled)
    when it can and ``_solve`` otherwise."""

    _twin: Any = None

    def __init__(self, n: int, b: float, K: float, K_d: float | None, dt_s: float) -> None:
        self.b, self.K, self.K_d, self.dt_s = b, K, K_d, dt_s
        self.r2b = math.sqrt(2.0 * b)
        self.q_tilde = np.zeros(n)
        self.tau_s = np.zeros(n)
        self.dq_s = np.zeros(n)

    def step(self, dq: Vec, s_in: Vec) -> tuple[Vec, Vec, float]:
        """→ (τ_s, the wave to send, port power q̇_sᵀτ_s) for the received wave ``s_in``."""
        twin = self._twin
        if twin is None:
            tau_s, s_out, dq_s = self._solve(dq, s_in)
        else:
            try:
                tau_s, s_out, dq_s = twin(dq, s_in, self.q_tilde, self.b, self.r2b, self.K,
                                          self.K_d, self.dt_s)
            except TypeError:  # an input it does not take (not float64, not contiguous, …)
                tau_s, s_out, dq_s = self._solve(dq, s_in)
        self.tau_s, self.dq_s = tau_s, dq_s
        return tau_s, s_out, float(dq_s.dot(tau_s))

    def _solve(self, dq: Vec, s_in: Vec) -> tuple[Vec, Vec, Vec]:
        raise NotImplementedError


class LocalPort(_Termination):
    """Local termination. Receives ``s_l⁻``, sends ``s_l⁺``.

    - ``K_d is None``: velocity-driven (Prop. 4, 6): ``q̇_ls = q̇_l`` and, from (13) and (11),
      ``τ_ls = √(2b) s_l⁻ + b q̇_l``.
    - otherwise a PI/D coupling (16)/(23): ``τ_ls = K q̃_l + K_d (q̇_l − q̇_ls)`` with (15)
      ``q̇_ls = (τ_ls − √(2b) s_l⁻)/b``, solved: ``q̇_ls = (K q̃_l + K_d q̇_l − √(2b) s_l⁻)/(b + K_d)``.
    """

    # step() → (τ_ls, s_l⁺ to send, port power)

    def _solve(self, dq: Vec, s_minus: Vec) -> tuple[Vec, Vec, Vec]:
        """→ (τ_ls, s_l⁺, q̇_ls); integrates q̃_l. The reference of ``_ports_c.local``."""
        b, r2b = self.b, self.r2b
        if self.K_d is None:
            dq_s = dq
            tau_s = r2b * s_minus + b * dq  # (11) with (13)
        elif self.K:
            dq_s = (self.K * self.q_tilde + self.K_d * dq - r2b * s_minus) / (b + self.K_d)  # (15)
            tau_s = self.K * self.q_tilde + self.K_d * (dq - dq_s)  # (16) / (23)
            self.q_tilde += self.dt_s * (dq - dq_s)
        else:  # K = 0, the D coupling (23): the same numbers without the K q̃ terms
            dq_s = (self.K_d * dq - r2b * s_minus) / (b + self.K_d)  # (15)
            tau_s = self.K_d * (dq - dq_s)  # (23)
        s_plus = (tau_s + b * dq_s) / r2b  # (13)
        return tau_s, s_plus, dq_s


class RemotePort(_Termination):
    """Remote termination. Receives ``s_r⁺``, sends ``s_r⁻``.

    ``τ_rs = −K q̃_r − K_d (q̇_r − q̇_rs)`` (Prop. 4, (16); ``K = 0`` gives (18)/(23)), with (10)
    ``s_r⁺ = (τ_rs + b q̇_rs)/√(2b)`` solved for the scattered velocity:
    ``q̇_rs = (√(2b) s_r⁺ + K q̃_r + K_d q̇_r)/(b + K_d)``.
    """

    # step() → (τ_rs, s_r⁻ to send, port power)
    K_d: float

    def _solve(self, dq: Vec, s_plus: Vec) -> tuple[Vec, Vec, Vec]:
        """→ (τ_rs, s_r⁻, q̇_rs); integrates q̃_r. The reference of ``_ports_c.remote``."""
        b, r2b, K, K_d = self.b, self.r2b, self.K, self.K_d
        if K:
            dq_s = (r2b * s_plus + K * self.q_tilde + K_d * dq) / (b + K_d)  # (10) solved
            tau_s = -K * self.q_tilde - K_d * (dq - dq_s)
            self.q_tilde += self.dt_s * (dq - dq_s)
        else:  # K = 0 (18)/(23): the same numbers without the K q̃ terms
            dq_s = (r2b * s_plus + K_d * dq) / (b + K_d)  # (10) solved
            tau_s = -K_d * (dq - dq_s)
        s_minus = (tau_s - b * dq_s) / r2b  # (13)
        return tau_s, s_minus, dq_s


#: the C twin of both ``_solve`` methods, or None (``teleopnet.native.extension``: not built,
#: ``TELEOPNET_NATIVE=0``, or a ``_solve`` edited since the twin was written to match it)
_C: Any = extension("teleopnet.laws._ports_c", LocalPort._solve, RemotePort._solve)
LocalPort._twin = None if _C is None else _C.local
RemotePort._twin = None if _C is None else _C.remote
