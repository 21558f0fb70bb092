"""The ``teleop demo`` summary, computed from what its processes wrote on exit.

Inputs: each site's decimated log (``--log``), the proxy's per-packet ground truth
(``--ground-truth``) and the exit summaries. The sites exchange nothing but their control packets;
the figures that need both sides (position error, channel energy) line up the two logs on
``CLOCK_MONOTONIC``, which is shared by the processes of one host.

Summary (``teleop demo --json``: one JSON object):

- ``sites.<side>``: ``ticks``, ``late_ticks`` (> 1 ms late), ``skipped_ticks``,
  ``period_jitter_p50_us``/``p99_us``/``max_us``, ``cpu_percent`` and more (:data:`SITE_KEYS`);
- ``channel.<direction>``: ``sent`` (by the sender), ``delivered`` (accepted by the receiver),
  ``dropped`` (by the impairment), ``rejected`` (failed validation, proxy + receiver),
  ``one_way_delay_p50_ms``/``p99_ms`` (sender tick → proxy release, from the proxy's ground
  truth), ``end_to_end_delay_p50_ms`` (sender tick → receiver's loop), ``tdot_rms_error`` (the
  receiver's online Ṫ estimate, logged at 100 Hz, against the imposed delay model's Ṫ at the
  receiver time, after 1 s);
- ``final_position_error`` (max ``|q_l − q_r|`` over the last second), ``rms_position_error``,
  ``channel_energy_min`` (wave laws), as the lockstep simulator computes them;
- ``plants.<side>`` (``teleop demo --plant mujoco``): each plant's states sent, commands
  accepted and refused (by reason), command age p50/p99 (plant ticks), holds, CPU, and ``site``:
  its states as its site counted them (accepted, refused by reason, watchdog ticks).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.metrics import align_on_local, tracking_metrics

__all__ = ["PLANT_KEYS", "SITE_KEYS", "WARMUP_S", "analyze", "plant_figures"]

#: the figures of a ``teleop-plant``'s exit summary the demo's ``plants.<side>`` keeps
PLANT_KEYS = ("ticks", "states_sent", "states_unsent", "commands_accepted", "commands_rejected",
              "commands_rejected_by_reason", "age_p50_ticks", "age_p99_ticks", "age_max_ticks",
              "holds", "status", "cpu_percent", "period_jitter_p99_us", "site_restarts",
              "sched_fifo")


def plant_figures(summaries: dict[str, dict[str, Any] | None]) -> dict[str, Any]:
    """``plants.<side>``: each ``teleop-plant-<side>``'s figures (:data:`PLANT_KEYS`) and,
    as ``site``, what its site counted of its states (the site summary's ``plant``)."""
    out: dict[str, Any] = {}
    for side in ("local", "remote"):
        name = f"teleop-plant-{side}"
        if name not in summaries:
            continue
        ps = summaries.get(name) or {}
        fig = {k: ps.get(k) for k in PLANT_KEYS}
        fig["site"] = (summaries.get(f"teleop-{side}") or {}).get("plant")
        out[side] = fig
    return out

WARMUP_S = 1.0  # Ṫ errors are scored after the first packet + this


def _load(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    with np.load(path) as f:
        d = {k: f[k] for k in f.files}
    d["meta"] = json.loads(str(d["meta"]))
    return d


def _pct(x: np.ndarray, p: float, scale: float = 1.0) -> float | None:
    return float(np.percentile(x, p) * scale) if x.size else None


SITE_KEYS = ("ticks", "late_ticks", "skipped_ticks", "stalls", "period_jitter_p50_us",
             "period_jitter_p99_us", "period_jitter_p999_us", "period_jitter_max_us",
             "lateness_p50_us", "lateness_p99_us", "lateness_max_us", "tick_busy_p50_us",
             "tick_busy_p99_us", "cpu_percent", "sent", "seq_next",
             "received", "rejected", "rejected_by_reason", "rx_seq", "ignored_old",
             "waves_lost_ticks", "waves_scaled_ticks", "wave_loss", "wave_loss_source",
             "sched_fifo", "fault", "coupled", "t0_mono_ns", "last_deadline_ns", "rate_hz",
             "telemetry", "recorder", "operator")


def analyze(local_log: Path, remote_log: Path, ground_truth: Path | None,
            summaries: dict[str, dict[str, Any] | None], specs: dict[str, Any] | None,
            has_channel_energy: bool) -> dict[str, Any]:
    """The demo's summary from the sites' logs, the proxy's ground truth and the exit lines."""
    logs = {"local": _load(local_log), "remote": _load(remote_log)}
    gt = _load(ground_truth) if ground_truth is not None else None
    sums = {"local": summaries.get("teleop-local"), "remote": summaries.get("teleop-remote")}
    psum = summaries.get("teleop-netem")
    out: dict[str, Any] = {"sites": {}, "channel": {}}
    for side in ("local", "remote"):
        s = sums[side] or {}
        out["sites"][side] = {k: s.get(k) for k in SITE_KEYS}
    if psum:
        dirs = psum.get("directions", {})
        out["proxy"] = {
            "cpu_percent": psum.get("cpu_percent"),
            **{f"{d}_release_error_{q}_us": dirs.get(d, {}).get(f"release_error_{q}_us")
               for d in ("local_to_remote", "remote_to_local") for q in ("p50", "p99", "max")},
        }
    t0 = {side: (lg["meta"]["t0_mono_ns"] / 1e9 if lg else None) for side, lg in logs.items()}
    for src, dst in (("local", "remote"), ("remote", "local")):
        name = f"{src}_to_{dst}"
        ssum, dsum = sums[src] or {}, sums[dst] or {}
        pd = (psum or {}).get("directions", {}).get(name, {})
        ch: dict[str, Any] = {
            "sent": ssum.get("sent"),
            "delivered": dsum.get("received"),
            "dropped": pd.get("dropped"),
            "duplicated": pd.get("duplicated"),
            "rejected": (dsum.get("rejected") or 0) + (pd.get("rejected") or 0),
            "proxy_received": pd.get("sent"),
            "proxy_released": pd.get("delivered"),
        }
        if ch["proxy_received"]:
            ch["loss_rate"] = (ch["dropped"] or 0) / ch["proxy_received"]
        if gt is not None and t0[src] is not None:
            rel = gt[f"{name}_release_actual"]
            ok = ~gt[f"{name}_dropped"] & np.isfinite(rel)
            owd = rel[ok] - (t0[src] + gt[f"{name}_t_send"][ok])
            imposed = rel[ok] - gt[f"{name}_arrival"][ok]
            ch.update(one_way_delay_p50_ms=_pct(owd, 50, 1e3),
                      one_way_delay_p99_ms=_pct(owd, 99, 1e3),
                      one_way_delay_mean_ms=float(owd.mean() * 1e3) if owd.size else None,
                      imposed_delay_mean_ms=float(imposed.mean() * 1e3) if imposed.size else None,
                      sender_to_proxy_p50_ms=_pct(gt[f"{name}_arrival"][ok]
                                                  - (t0[src] + gt[f"{name}_t_send"][ok]), 50, 1e3),
                      release_error_p50_us=_pct(rel[ok] - gt[f"{name}_release_scheduled"][ok],
                                                50, 1e6),
                      release_error_p99_us=_pct(rel[ok] - gt[f"{name}_release_scheduled"][ok],
                                                99, 1e6))
        rl, t_src, t_dst = logs[dst], t0[src], t0[dst]
        if rl is not None and t_src is not None and t_dst is not None:
            e2e = (t_dst + rl["rx_t_recv"]) - (t_src + rl["rx_t_send"])
            ch["end_to_end_delay_p50_ms"] = _pct(e2e, 50, 1e3)
            ch["end_to_end_delay_p99_ms"] = _pct(e2e, 99, 1e3)
            ch["tdot_rms_error"] = _tdot_error(rl, t_dst, t_src,
                                               specs.get(name) if specs else None)
        out["channel"][name] = ch
    plants = plant_figures(summaries)
    if plants:
        out["plants"] = plants
    out.update(_tracking(logs, t0, has_channel_energy))
    out["has_channel_energy"] = has_channel_energy  # a wave law (its channel holds energy)
    return out


def _tdot_error(rl: dict[str, Any], t0_dst: float, t0_src: float, spec: Any) -> float | None:
    """RMS of the receiver's Ṫ estimate against the delay model's Ṫ at the receiver time (in
    the sender's clock, the model's time axis), after the first packet + WARMUP_S."""
    if spec is None or rl["t"].size == 0:
        return None
    got = np.isfinite(rl["peer_t"])
    if not got.any():
        return None
    t_first = rl["t"][np.argmax(got)]
    idx = np.nonzero(rl["t"] >= t_first + WARMUP_S)[0]
    if idx.size == 0:
        return None
    t_recv_in_sender = t0_dst + rl["t"][idx] - t0_src
    truth = np.array([spec.delay.tdot_true(float(t)) for t in t_recv_in_sender])
    return float(np.sqrt(np.mean((rl["tdot"][idx] - truth) ** 2)))


def _tracking(logs: dict[str, Any], t0: dict[str, float | None], has_E: bool) -> dict[str, Any]:
    loc, rem = logs["local"], logs["remote"]
    res: dict[str, Any] = {"final_position_error": None, "rms_position_error": None,
                           "channel_energy_min": None, "overlap_s": None}
    if loc is None or rem is None or loc["t"].size < 2 or rem["t"].size < 2:
        return res
    assert t0["local"] is not None and t0["remote"] is not None
    al = align_on_local(t0["local"] + loc["t"], t0["remote"] + rem["t"], q=rem["q"],
                        E_port=rem["E_port"])
    if al is None:
        return res
    m, ts, r = al
    E = None
    if has_E:
        E_l, E_r = loc["E_port"][m], r["E_port"]
        E = (E_l - E_l[0]) - (E_r - E_r[0])
    res.update(tracking_metrics(ts, loc["q"][m], r["q"], E=E))
    return res
