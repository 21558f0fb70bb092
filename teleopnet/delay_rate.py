"""Delay-rate estimation from the peer's timestamps (Remark 4) and the wave gain γ of (24).

What is measured
----------------
Every packet carries the sender's clock ``f(t) = t`` (``t_send_s``). At receiver time ``t`` the
newest sender timestamp received is ``σ(t) = f(t − T(t))``, whose rate is ``σ̇ = 1 − Ṫ(t)``. The
variable-delay laws scale the incoming waves (24) or delayed velocities (26), (29), (31) by
``γ = √(1 − Ṫ)``. Only the *rate* of the two clocks has to agree: an offset between the hosts
(``t_send_s`` may be ~1e4 s away from ``t_recv_s``) cancels, and every sum below is taken over
re-centred values (``t − t_anchor``), so the offset costs no floating-point precision.

Algorithm
---------
Only packets that advance the newest sender time are used ("the newest sender time wins"): a
packet older than the newest one (reordering) or equal to it (a duplicate) leaves the estimate
alone. The accepted points ``(t_recv, t_send)`` are exactly the upper envelope ``σ(t)`` sampled at
its jumps. Over a sliding window of ``window_s`` seconds of receiver time the estimator fits, by
least squares, a *quadratic* ``z(t) = a + b (t − t_n) + c (t − t_n)²`` to
``z = (t_send − t_recv) − const`` (minus the delay variation), centred at the newest point
``t_n``, and reports ``Ṫ̂ = −b``: the slope of the fit *at the window's newest point*. A straight
line fitted over the same window reports the slope at the window's middle, i.e. lags by
``window_s/2`` (≈ 0.02 RMS on the reference profile below with a 0.1 s window); the quadratic term
removes that lag and leaves a curvature bias of about ``0.1 · T⃛ · window_s²`` plus noise.
The fit is kept as running sums (Σu⁰…Σu⁴, Σz, Σuz, Σu²z, with ``u = (t_recv − anchor)/window_s``)
updated in O(1) per packet with pure-Python floats; the points leaving the window are subtracted;
once per window the anchor is moved and the sums are recomputed from the buffered points (this
bounds the rounding drift and keeps ``u`` in [0, 2]). The 3×3 normal equations are solved lazily in
``tdot()`` and cached until the next accepted packet.

Warm-up: until the accepted points span ``min_span_frac · window_s`` (and number ``min_points``)
the estimate is 0 (constant delay assumed); until they span ``quad_span_frac · window_s`` a
straight line is fitted (its noise is 16× smaller in variance on a short span, its lag ≤ span/2).
After start, ``reset()``, a restart of the peer, or a loss burst longer than ``window_s`` (the
window then holds a single point) the estimator re-learns the same way, so a gap can never blow up:
the fit only ever sees the points inside the window, and a held value is never extrapolated.

Measured on the reference profile (delay by send time ``d(t_s) = 0.1 + 0.05 sin(2π·0.5·t_s)``,
so ``Ṫ = d′/(1 + d′)`` swings ±0.16 at the receiver; ±1 ms uniform jitter; 5 % Gilbert–Elliott
loss with mean burst 3.5 packets; 1 kHz; scored every 1 ms of receiver time after 1 s), with the
default 0.2 s window: RMS error ≈ 0.0064 (peak ≈ 0.025, at the sharp minimum Ṫ ≈ −0.19, on the
safe side); a plain 0.1 s line fit gives ≈ 0.019. Cost in CPython 3.11: ≈ 1 µs per ``update``,
≈ 2 µs for ``update`` + ``gamma``. See ``tests/test_delay_rate.py`` and
``tests/bench/bench_delay_rate.py``.

Energy: why γ must not be overestimated, and the default guard
---------------------------------------------------------------
Let ``e = Ṫ̂ − Ṫ`` be the estimation error and ``m = gamma_margin``. The channel delivers
``γ̂² |s|²`` per unit receiver time while the samples it consumes carried ``(1 − Ṫ) |s|²``
(eq. 25: the channel is passive iff ``γ² ≤ 1 − Ṫ``). Unclipped, the excess power is
``(γ̂² − (1 − Ṫ)) |s|² = −(e + m) |s|²``, i.e. a fraction ``−(e + m)/(1 − Ṫ)`` of the wave power
passing through is *created* whenever the estimator underestimates Ṫ by more than the margin. The
error has two parts: (i) noise (σ ≈ 3e-3 on the profile above), zero mean, so its energy averages
out over a few windows; (ii) a curvature bias ≈ ``0.1 · T⃛ · window_s²`` correlated with the delay
profile (≤ ≈ 0.012 on the profile above), which does not average to exactly zero over a cycle.
Measured with γ allowed above 1 (``gamma_max = 1.5``), delivered/consumed energy is 1.000–1.001:
the estimator is unbiased on average to ~0.1 % of the wave energy.

Defaults (chosen, with numbers in the tests):

* ``gamma_max = 1.0``: γ is never above 1, so when the delay shrinks (Ṫ < 0) the energy the
  channel could return, ``−Ṫ |s|²``, is dissipated instead. Over any delay profile that returns to
  its start, ``∫ max(0, −Ṫ) dt = ∫ max(0, Ṫ) dt``: the clip discards (per unit ``|s|²``) the whole
  decrease of the delay, ≈ 5 % of the wave energy on the profile above, far more than the
  ~0.1 % the estimation bias can create: the channel is net dissipative. ``gamma_max > 1``
  is allowed only while the estimate is *confident* (a full quadratic fit over at least
  ``quad_span_frac · window_s``); otherwise γ is still capped at 1.
* ``gamma_margin = 0.0`` by default, to keep performance; set it to a few times the RMS error
  (e.g. 0.015–0.03) for a pointwise guarantee ``γ̂² ≤ 1 − Ṫ`` whenever ``|e| ≤ m``.
* ``tdot_max = 0.9``: ``|Ṫ̂|`` is clipped (A4: ``|Ṫ| < 1``), so γ stays finite and a wild fit
  cannot produce γ near 0 or far above 1.
* Staleness (``gamma(t_now_s=...)``): while no packet advances the newest sender time, the
  receiver holds an old sample, i.e. the held signal's true rate is ``σ̇ = 0`` and strict passivity
  would need ``γ = 0``. Holds shorter than ``stale_s`` are the normal loss-burst regime (a 5 %
  Gilbert–Elliott burst of 50 packets has probability ~1e-7) and their energy is accounted for on
  average by the fit (the skipped samples at the end of a hold are never delivered). Beyond
  ``stale_s``, γ² ramps linearly to ``gamma_min²`` over ``stale_ramp_s`` (a ramp, not a step, to
  avoid a force jump). ``tdot()`` itself is *held* at the last fit during a hold: decaying it to 0
  would mean γ → 1, the opposite of conservative when the usual cause of a hold (congestion) is a
  growing delay.
* Warm-up: before enough data ``Ṫ̂ = 0`` and γ ≤ 1; this lasts ``min_span_frac · window_s``
  (50 ms by default), so the energy it can create is at most ``Ṫ · 50 ms · |s|²`` per re-learn.

Timestamp rules
---------------
* Non-finite timestamps, and any beyond ±1e10 s, are rejected (counted in ``n_rejected``).
* ``t_recv_s`` is the receiver's monotonic clock; a value smaller than the previous one is
  treated as equal to it.
* ``t_send_s == newest``: duplicate, ignored (``n_duplicates``). ``newest − restart_jump_s ≤
  t_send_s < newest``: reordered/old, ignored (``n_out_of_order``).
* Peer restart: a timestamp more than ``restart_jump_s`` *behind* the newest, or one that advances
  more than ``restart_jump_s`` *faster* than the receiver clock since the newest packet
  (``Δt_send − Δt_recv > restart_jump_s``; in a real channel this difference is a drop of the
  delay, bounded by the largest delay), starts a candidate timeline. Once ``restart_confirm``
  consecutive-in-time packets agree with the candidate (each advancing it, consistently with the
  rule above) the estimator resets and re-learns from the candidate's newest packet
  (``n_restarts``). A packet accepted on the current timeline clears the candidate, so a single
  stray packet from another timeline never resets the estimator, and old-session packets still
  in flight after a restart only postpone the switch until ``restart_confirm`` new-timeline
  packets have arrived after the last of them. A peer that restarts less than
  ``restart_jump_s`` after its own start looks like a reordered stream until its clock passes the
  old newest value (γ then goes conservative through the staleness rule); the site may call
  ``reset()`` itself when it knows of a restart (e.g. from the packet sequence number).
"""

from __future__ import annotations

import math
from collections import deque

from teleopnet.errors import ConfigError
from teleopnet.site_config import DelayRateConfig

__all__ = ["DelayRateConfig", "DelayRateEstimator"]

#: Timestamps beyond ±1e10 s (≈ 317 years; a double still resolves ~2 µs there) are rejected.
_T_ABS_MAX = 1e10
_DEFAULT_CONFIG = DelayRateConfig()


class DelayRateEstimator:
    """Ṫ̂ and γ from the stream of ``(t_recv_s, t_send_s)`` of the received packets.

    Call :meth:`update` for every received packet, in arrival order, then read :meth:`tdot` and
    :meth:`gamma` (pass ``t_now_s`` to :meth:`gamma` to get the staleness rule). Not thread-safe.
    """

    __slots__ = (
        "_cand_count", "_cand_recv", "_cand_send", "_cfg", "_confident", "_dirty", "_gmax2_conf",
        "_gmax2_unconf", "_gmin2", "_inv_w", "_jump", "_last_recv", "_min_pts", "_min_span_u",
        "_newest_recv", "_newest_send", "_quad_span_u", "_rx", "_s1", "_s2", "_s3", "_s4", "_t0",
        "_t1", "_t2", "_tdot", "_tx", "_u_newest", "_window", "_x0", "_y0",
        "n_accepted", "n_duplicates", "n_out_of_order", "n_rejected", "n_restarts",
    )

    def __init__(self, config: DelayRateConfig = _DEFAULT_CONFIG) -> None:
        if not isinstance(config, DelayRateConfig):
            raise ConfigError(f"config must be a DelayRateConfig, got {type(config).__name__}")
        self._cfg = config
        self._window = config.window_s
        self._inv_w = 1.0 / config.window_s
        self._jump = config.restart_jump_s
        self._min_pts = config.min_points
        self._min_span_u = config.min_span_frac
        self._quad_span_u = config.quad_span_frac
        self._gmin2 = config.gamma_min**2
        self._gmax2_conf = config.gamma_max**2
        self._gmax2_unconf = min(min(config.gamma_max, 1.0) ** 2, 1.0 - config.warmup_tdot)
        self._rx: deque[float] = deque()
        self._tx: deque[float] = deque()
        self.reset()

    @property
    def config(self) -> DelayRateConfig:
        return self._cfg

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget everything (estimate, timeline, restart candidate and counters)."""
        self._clear_timeline()
        self._last_recv = -math.inf
        self._cand_count = 0
        self._cand_send = 0.0
        self._cand_recv = 0.0
        self.n_accepted = 0
        self.n_duplicates = 0
        self.n_out_of_order = 0
        self.n_rejected = 0
        self.n_restarts = 0

    def _clear_timeline(self) -> None:
        self._rx.clear()
        self._tx.clear()
        self._newest_send: float | None = None
        self._newest_recv = 0.0
        self._x0 = 0.0
        self._y0 = 0.0
        self._u_newest = 0.0
        self._s1 = self._s2 = self._s3 = self._s4 = 0.0
        self._t0 = self._t1 = self._t2 = 0.0
        self._dirty = False
        self._tdot = 0.0
        self._confident = False

    def newest_send_s(self) -> float | None:
        """Newest sender timestamp accepted on the current timeline (None before any)."""
        return self._newest_send

    def newest_recv_s(self) -> float | None:
        """Receiver time at which :meth:`newest_send_s` arrived (None before any)."""
        return None if self._newest_send is None else self._newest_recv

    @property
    def n_points(self) -> int:
        """Accepted points currently inside the fit window."""
        return len(self._rx)

    @property
    def confident(self) -> bool:
        """True while a full quadratic fit backs the estimate (γ may then exceed 1)."""
        if self._dirty:
            self._solve()
        return self._confident

    # ----------------------------------------------------------------- update

    def update(self, t_recv_s: float, t_send_s: float) -> None:
        """Feed one received packet: its arrival time (receiver clock) and its ``t_send_s``. A
        point advancing the newest sender time enters the fit here; others: :meth:`_off_newest`."""
        # Also rejects NaN (every comparison is False) and ±inf.
        if not (-_T_ABS_MAX < t_recv_s < _T_ABS_MAX and -_T_ABS_MAX < t_send_s < _T_ABS_MAX):
            self.n_rejected += 1
            return
        if t_recv_s < self._last_recv:
            t_recv_s = self._last_recv
        else:
            self._last_recv = t_recv_s
        newest = self._newest_send
        if newest is None:
            self._start(t_recv_s, t_send_s)
            return
        ds = t_send_s - newest
        if ds <= 0.0 or ds - (t_recv_s - self._newest_recv) > self._jump:
            self._off_newest(t_recv_s, t_send_s, ds)
            return
        self._cand_count = 0
        self._newest_send = t_send_s
        self._newest_recv = t_recv_s
        self.n_accepted += 1
        self._dirty = True
        rx, tx, x0, y0, iw = self._rx, self._tx, self._x0, self._y0, self._inv_w
        s1, s2, s3, s4 = self._s1, self._s2, self._s3, self._s4
        t0, t1, t2 = self._t0, self._t1, self._t2
        # Several packets released at the same receiver instant: only the newest is a point of
        # the envelope σ(t); replace the previous one instead of stacking points vertically.
        # Points that left the window are removed the same way (same arithmetic as when added).
        cut = t_recv_s - self._window
        while rx and (rx[-1] == t_recv_s or rx[0] < cut):
            if rx[-1] == t_recv_s:
                xr, xs = rx.pop(), tx.pop()
            else:
                xr, xs = rx.popleft(), tx.popleft()
            dx = xr - x0
            u = dx * iw
            z = (xs - y0) - dx
            uu = u * u
            s1, s2, s3, s4 = s1 - u, s2 - uu, s3 - uu * u, s4 - uu * uu
            t0, t1, t2 = t0 - z, t1 - u * z, t2 - uu * z
        if not rx:
            self._x0 = x0 = t_recv_s
            self._y0 = y0 = t_send_s
            s1 = s2 = s3 = s4 = t0 = t1 = t2 = 0.0
        dx = t_recv_s - x0
        u = dx * iw
        rx.append(t_recv_s)
        tx.append(t_send_s)
        if u > 2.0:  # once per window: a new origin, the sums recomputed
            self._reanchor()
            return
        z = (t_send_s - y0) - dx
        uu = u * u
        self._s1, self._s2, self._s3, self._s4 = s1 + u, s2 + uu, s3 + uu * u, s4 + uu * uu
        self._t0, self._t1, self._t2 = t0 + z, t1 + u * z, t2 + uu * z
        self._u_newest = u

    def _off_newest(self, t_recv_s: float, t_send_s: float, ds: float) -> None:
        """A packet that does not advance the newest sender time (``ds = t_send_s − newest``
        ≤ 0), or advances it faster than the receiver's clock by more than ``restart_jump_s``:
        a duplicate, a reordered one, or one towards a restart (see the module doc)."""
        if ds == 0.0:
            self.n_duplicates += 1
        elif -self._jump <= ds < 0.0:
            self.n_out_of_order += 1
        else:
            self._candidate(t_recv_s, t_send_s)

    def _start(self, t_recv_s: float, t_send_s: float) -> None:
        self._clear_timeline()
        self._newest_send = t_send_s
        self._newest_recv = t_recv_s
        self._x0 = t_recv_s
        self._y0 = t_send_s
        self._rx.append(t_recv_s)
        self._tx.append(t_send_s)
        self.n_accepted += 1
        self._dirty = True

    def _reanchor(self) -> None:
        """Move the origin to the oldest buffered point and recompute the sums exactly."""
        rx = self._rx
        tx = self._tx
        x0 = rx[0]
        y0 = tx[0]
        iw = self._inv_w
        s1 = s2 = s3 = s4 = t0 = t1 = t2 = 0.0
        u = 0.0
        for xr, xs in zip(rx, tx, strict=True):
            dx = xr - x0
            u = dx * iw
            z = (xs - y0) - dx
            uu = u * u
            s1 += u
            s2 += uu
            s3 += uu * u
            s4 += uu * uu
            t0 += z
            t1 += u * z
            t2 += uu * z
        self._x0 = x0
        self._y0 = y0
        self._s1, self._s2, self._s3, self._s4 = s1, s2, s3, s4
        self._t0, self._t1, self._t2 = t0, t1, t2
        self._u_newest = u

    def _candidate(self, t_recv_s: float, t_send_s: float) -> None:
        """A packet off the current timeline: count it towards a restart (see module doc)."""
        if self._cand_count > 0:
            cs = self._cand_send
            dr = t_recv_s - self._cand_recv
            if t_send_s == cs:
                self.n_duplicates += 1
                return
            if cs < t_send_s and dr <= self._jump and (t_send_s - cs) - dr <= self._jump:
                self._cand_count += 1
            elif cs - self._jump <= t_send_s < cs and dr <= self._jump:
                self.n_out_of_order += 1
                return
            else:
                self._cand_count = 1
        else:
            self._cand_count = 1
        self._cand_send = t_send_s
        self._cand_recv = t_recv_s
        if self._cand_count >= self._cfg.restart_confirm:
            self._cand_count = 0
            self.n_restarts += 1
            self._start(t_recv_s, t_send_s)
        else:
            self.n_out_of_order += 1

    # --------------------------------------------------------------- estimate

    def _solve(self) -> None:
        self._dirty = False
        self._tdot = 0.0
        self._confident = False
        rx = self._rx
        n = len(rx)
        if n < self._min_pts:
            return
        un = self._u_newest
        span_u = (rx[-1] - rx[0]) * self._inv_w
        if span_u < self._min_span_u or span_u <= 0.0:
            return
        # Moments about the newest point v = u − u_n (binomial shift of the running sums).
        m0 = float(n)
        s1, s2, s3, s4 = self._s1, self._s2, self._s3, self._s4
        t0, t1, t2 = self._t0, self._t1, self._t2
        un2 = un * un
        m1 = s1 - un * m0
        m2 = s2 - 2.0 * un * s1 + un2 * m0
        n0 = t0
        n1 = t1 - un * t0
        b = math.nan
        quad = span_u >= self._quad_span_u
        if quad:
            m3 = s3 - 3.0 * un * s2 + 3.0 * un2 * s1 - un2 * un * m0
            m4 = s4 - 4.0 * un * s3 + 6.0 * un2 * s2 - 4.0 * un2 * un * s1 + un2 * un2 * m0
            n2 = t2 - 2.0 * un * t1 + un2 * t0
            c00 = m2 * m4 - m3 * m3
            c01 = m1 * m4 - m3 * m2
            c02 = m1 * m3 - m2 * m2
            det = m0 * c00 - m1 * c01 + m2 * c02
            if det > 1e-9 * m0 * m2 * m4:
                b = (m0 * (n1 * m4 - m3 * n2) - n0 * c01 + m2 * (m1 * n2 - n1 * m2)) / det
            else:
                quad = False
        if not quad:
            det = m0 * m2 - m1 * m1
            if det > 1e-9 * m0 * m2:
                b = (m0 * n1 - m1 * n0) / det
        if not math.isfinite(b):
            return
        td = -b * self._inv_w
        lim = self._cfg.tdot_max
        if td > lim:
            td = lim
        elif td < -lim:
            td = -lim
        self._tdot = td
        self._confident = quad

    def tdot(self) -> float:
        """Current estimate Ṫ̂ at the newest accepted packet (0 before enough data).

        Held (not decayed) while no packet arrives; see the module doc.
        """
        if self._dirty:
            self._solve()
        return self._tdot

    def gamma(self, t_now_s: float | None = None) -> float:
        """``√clip(1 − Ṫ̂ − gamma_margin, gamma_min², gmax²)``, ``gmax² = gamma_max²`` if confident
        else ``min(gamma_max², 1, 1 − warmup_tdot)``.

        With ``t_now_s`` (receiver clock), a hold longer than ``stale_s`` since the newest packet
        ramps γ² down to ``gamma_min²`` over ``stale_ramp_s``.
        """
        if self._dirty:
            self._solve()
        g2 = 1.0 - self._tdot - self._cfg.gamma_margin
        hi = self._gmax2_conf if self._confident else self._gmax2_unconf
        lo = self._gmin2
        if g2 > hi:
            g2 = hi
        if g2 < lo:
            g2 = lo
        if t_now_s is not None and self._newest_send is not None:
            late = t_now_s - self._newest_recv - self._cfg.stale_s
            if late > 0.0:
                ramp = self._cfg.stale_ramp_s
                f = 0.0 if late >= ramp else 1.0 - late / ramp
                g2 = lo + (g2 - lo) * f
        return math.sqrt(g2)
