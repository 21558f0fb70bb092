"""The 1-DOF difference mode of P+d and PD+d: characteristic roots, stability boundary, and a
simulation.

Derivation. P+d (30) on two equal 1-DOF arms (inertia m, A2: gravity compensated, free motion:
τ_h = τ_e = 0), equal gains K_l = K_r = K, B_l = B_r = B and a symmetric constant delay
T_l = T_r = T. With the signs of (1) (the local torque subtracted, the remote one added):

    m q̈_l = −τ_l = −K (q_l − q_r(t − T)) − B q̇_l
    m q̈_r = +τ_r = −K (q_r − q_l(t − T)) − B q̇_r

Subtracting, the coordination error x = q_l − q_r obeys the scalar retarded DDE

    m ẍ + B ẋ + K x + K x(t − T) = 0,   characteristic  f(s) = m s² + B s + K (1 + e^{−sT}),

(the sum q_l + q_r gets ``K(1 − e^{−sT})``, with a root at s = 0: where the pair rests). On a
multi-DOF arm with M ≈ const the same holds per eigen-direction of M with m its eigen-inertia.

PD+d (29) with γ = 1 (a constant delay) adds ``K_d(q̇_l − q̇_r(t − T))`` to τ_l and its mirror to
τ_r, so ``m ẍ + (B + K_d) ẋ + K_d ẋ(t − T) + K x + K x(t − T) = 0``:
``f(s) = m s² + B s + (K + K_d s)(1 + e^{−sT})``. Every function here takes ``K_d`` (default 0:
P+d).

Boundary. A root crosses the imaginary axis at s = iω when (real and imaginary parts of f)
``K(1 + cos ωT) + K_d ω sin ωT = mω²`` and ``B = K sin(ωT)/ω − K_d(1 + cos ωT)``. For P+d the
first has one root ω* in (0, π/T) (its left side minus the right falls monotonically from 2K),
and the crossing damping is ``B* = K sin(ω*T)/ω*``: the mode is stable for B > B* (and B* → K·T
as m → ∞: the proof's ``4B² > (2T)²K²`` is nearly tight on heavy arms; the printed
``4B² > 2T²K²`` admits B* > B ≥ KT/√2 there). Roots with ωT > π need ``mω² ≤ 2K`` and give
B ≤ 0 up to ωT = 2π, so for T < 2π·√(m/2K) there is no other crossing with B > 0. With K_d
the crossings are found by scanning ω up to where ``mω² > 2K + K_d ω`` (no crossing beyond) and
B* is the largest crossing damping; at low frequency the K_d term adds ≈ 2K_d of damping, so
B* ≈ K·T − 2K_d on a heavy arm (≤ 0: stable at every B ≥ 0).

Roots. :func:`roots` takes the (N, N) Padé approximant of e^{−sT}, whose numerator makes a
polynomial of degree N + 2, finds its roots and polishes every one by Newton's method on the
exact f; :func:`rightmost_root` is the one with the largest real part. A retarded DDE has
finitely many roots right of any vertical line, and its roots far from the origin run off to the
left (|m s²| ≈ K|e^{−sT}|), so the rightmost root is near the origin where Padé is accurate.

Simulation. :func:`simulate` integrates the DDE (RK4 at a fixed step h that divides T, the
delayed x and ẋ from a cubic Hermite interpolation of the stored history) for many parameter
sets at once: its series go to the outcome classifier in the tests, whose verdict must match
the sign of the rightmost root's real part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["char", "critical_damping", "rightmost_root", "roots", "simulate"]


def char(s: complex, m: float, B: float, K: float, T: float, K_d: float = 0.0) -> complex:
    """``f(s) = m s² + B s + (K + K_d s)(1 + e^{−sT})``."""
    return complex(m * s * s + B * s + (K + K_d * s) * (1.0 + np.exp(-s * T)))


def _dchar(s: complex, m: float, B: float, K: float, T: float, K_d: float = 0.0) -> complex:
    e = np.exp(-s * T)
    return complex(2.0 * m * s + B + K_d * (1.0 + e) - T * (K + K_d * s) * e)


def _pade_coeffs(n: int) -> np.ndarray:
    """c_k of the Padé (n, n) approximant ``e^{−z} ≈ P(−z)/P(z)``, ``P(z) = Σ c_k z^k``."""
    return np.array([math.factorial(2 * n - k) * math.factorial(n)
                     / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
                     for k in range(n + 1)])


def roots(m: float, B: float, K: float, T: float, order: int = 24, K_d: float = 0.0
          ) -> list[complex]:
    """The characteristic roots near the origin (see module), polished on the exact f,
    duplicates removed, sorted by real part, largest first."""
    if not (m > 0 and B >= 0 and K > 0 and T >= 0 and K_d >= 0):
        raise ValueError("difference mode: need m > 0, B ≥ 0, K > 0, T ≥ 0, K_d ≥ 0")
    if T == 0:
        cand = list(np.roots([m, B + 2.0 * K_d, 2.0 * K]))
    else:
        c = _pade_coeffs(order)
        # P(sT) and P(−sT) as polynomials in s (highest power first for numpy)
        p_pos = np.array([c[k] * T**k for k in range(order + 1)])[::-1]
        p_neg = np.array([c[k] * (-T) ** k for k in range(order + 1)])[::-1]
        # f·P(sT) ≈ (m s² + B s) P(sT) + (K_d s + K)(P(sT) + P(−sT))
        poly = np.polyadd(np.polymul([m, B, 0.0], p_pos),
                          np.polymul([K_d, K], np.polyadd(p_pos, p_neg)))
        cand = list(np.roots(poly))
    out: list[complex] = []
    for s0 in cand:
        s = _newton(complex(s0), m, B, K, T, K_d)
        if abs(char(s, m, B, K, T, K_d)) > 1e-8 * (K + (K_d + m * abs(s)) * abs(s)):
            continue  # Newton did not land on a root of f (a spurious Padé root far out)
        if all(abs(s - r) > 1e-7 * max(1.0, abs(s)) for r in out):
            out.append(s)
    if not out:
        raise ArithmeticError(f"difference mode: no root found for m={m}, B={B}, K={K}, T={T}")
    return sorted(out, key=lambda z: -z.real)


def _newton(s: complex, m: float, B: float, K: float, T: float, K_d: float) -> complex:
    for _ in range(60):
        d = _dchar(s, m, B, K, T, K_d)
        if d == 0:
            break
        step = char(s, m, B, K, T, K_d) / d
        s -= step
        if abs(step) < 1e-13 * max(1.0, abs(s)):
            break
    return s


def rightmost_root(m: float, B: float, K: float, T: float, K_d: float = 0.0) -> complex:
    """The root with the largest real part (its imaginary part ≥ 0)."""
    r = roots(m, B, K, T, K_d=K_d)[0]
    return complex(r.real, abs(r.imag))


def critical_damping(m: float, K: float, T: float, K_d: float = 0.0) -> float:
    """B* (N·m·s/rad): the mode is stable for B > B*, unstable just below (see module); ≤ 0
    (PD+d on a heavy arm): stable at every B ≥ 0."""
    if T <= 0:
        return -2.0 * K_d
    if K_d == 0.0:  # the one crossing with B > 0 lies in (0, π/T), see module
        w = _bisect_crossing(m, K, T, 0.0, 0.0, math.pi / T)
        return K * math.sin(w * T) / w
    w_max = (K_d + math.sqrt(K_d * K_d + 8.0 * m * K)) / (2.0 * m)  # mω² > 2K + K_d ω beyond
    grid = np.linspace(0.0, w_max, 4001)[1:]
    g = K * (1.0 + np.cos(grid * T)) + K_d * grid * np.sin(grid * T) - m * grid * grid
    best = -math.inf
    for i in np.flatnonzero(np.sign(g[1:]) != np.sign(g[:-1])):
        w = _bisect_crossing(m, K, T, K_d, float(grid[i]), float(grid[i + 1]))
        best = max(best, K * math.sin(w * T) / w - K_d * (1.0 + math.cos(w * T)))
    return best if math.isfinite(best) else -2.0 * K_d


def _bisect_crossing(m: float, K: float, T: float, K_d: float, lo: float, hi: float) -> float:
    """The ω in [lo, hi] where ``K(1 + cos ωT) + K_d ω sin ωT − mω²`` changes sign."""
    def g(w: float) -> float:
        return K * (1.0 + math.cos(w * T)) + K_d * w * math.sin(w * T) - m * w * w
    g_lo = g(lo)
    for _ in range(200):
        if hi - lo <= 1e-14 * hi:
            break
        mid = 0.5 * (lo + hi)
        if (g(mid) > 0) == (g_lo > 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def simulate(m: Sequence[float], B: Sequence[float], K: Sequence[float], T: Sequence[float],
             duration_s: float, h: float = 1e-3, x0: float = 0.1, v0: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, ẋ) of ``m ẍ + B ẋ + K x + K x(t − T) = 0`` for each parameter set (columns),
    history x = x0, ẋ = 0 for t < 0 and ẋ(0) = v0; every T must be a multiple of h."""
    mm, bb, kk, tt = (np.asarray(a, dtype=float) for a in (m, B, K, T))
    D = np.rint(tt / h).astype(int)
    if np.any(np.abs(D * h - tt) > 1e-9) or np.any(D < 1):
        raise ValueError("difference mode: every delay must be a positive multiple of h")
    n = round(duration_s / h)
    cols = np.arange(len(mm))
    pad = int(D.max()) + 1
    X = np.full((pad + n + 1, len(mm)), x0)  # row pad + k: x(k h); rows before: the history
    V = np.zeros_like(X)
    V[pad] = v0

    def delayed(k: int, frac: float) -> np.ndarray:
        """x(t_k + frac·h − T): cubic Hermite between stored samples j and j + 1."""
        j = pad + k - D
        x_a, x_b, v_a, v_b = X[j, cols], X[j + 1, cols], V[j, cols], V[j + 1, cols]
        u = frac
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        return h00 * x_a + h10 * h * v_a + h01 * x_b + h11 * h * v_b

    def acc(x: np.ndarray, v: np.ndarray, xd: np.ndarray) -> np.ndarray:
        return -(bb * v + kk * x + kk * xd) / mm

    for k in range(n):
        x, v = X[pad + k], V[pad + k]
        d0, dh, d1 = delayed(k, 0.0), delayed(k, 0.5), delayed(k, 1.0)
        k1x, k1v = v, acc(x, v, d0)
        k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v, dh)
        k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v, dh)
        k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v, d1)
        X[pad + k + 1] = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        V[pad + k + 1] = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    t = np.arange(n + 1) * h
    return t, X[pad:], V[pad:]
