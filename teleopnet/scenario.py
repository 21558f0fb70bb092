"""Scenarios: TOML files naming the arms, controller, gains, human, environment, channel and run.

A scenario is looked up by name among the shipped ones (``teleopnet/scenarios/*.toml``) or read
from a path. Every value is validated; a bad one raises ``ScenarioError`` with one line naming the
key, the value and what is allowed. Layout::

    name = "push-release"
    description = "..."
    duration_s = 8.0          # simulated seconds
    seed = 1
    rate_hz = 1000.0          # control rate of both sites
    controller = "pd+d"       # default controller (``--controller`` overrides)

    [arms]                    # planar2 | sample6 | path to a URDF (relative to this file)
    local = "planar2"
    remote = "planar2"

    [initial]                 # optional initial joint positions, rad
    q_local = [0.0, 0.0]
    q_remote = [0.0, 0.0]

    [gains."pd+d"]            # optional per-controller gain overrides
    B_l = 2.0

    [human]                   # see teleopnet.human
    profile = "hold-release"
    offset_rad = [0.6, -0.4]
    release_s = 2.0

    [operator]                # only with [human] profile = "operator": the hand's coupling to
    stiffness_N_m = 100.0     # an operator's set-points, see teleopnet.operator.hand

    [environment]             # see teleopnet.environment
    kind = "free"

    [channel.local_to_remote] # see netem.channel: delay, loss, duplicate_p, order
    delay = { model = "constant", delay_s = 0.1 }

    [site]                    # receive policy, see teleopnet.site.ReceivePolicy
    wave_loss = "zero"        # zero | hold | energy-bounded (lost scattering waves); when
                              # absent: zero in the simulator, energy-bounded in the
                              # real-time sites; --wave-loss wins over both
    tdpa = false              # time-domain passivity controller (teleopnet.tdpa)

    [safety]                  # limits, watchdog, safe hold: see teleopnet.safety (optional in
    enabled = true            # the simulator; the real-time sites always run it)
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from netem.channel import DirectionSpec
from teleopnet.delay_rate import DelayRateConfig
from teleopnet.environment import EnvironmentSpec
from teleopnet.errors import ConfigError, ScenarioError
from teleopnet.human import HumanSpec
from teleopnet.operator.hand import OperatorSpec
from teleopnet.safety import SafetyConfig
from teleopnet.site import REALTIME_WAVE_LOSS, ReceivePolicy

TOP_KEYS = {
    "name", "description", "duration_s", "seed", "rate_hz", "controller", "arms", "initial",
    "gains", "human", "operator", "environment", "channel", "site", "safety",
}


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    seed: int
    rate_hz: float
    controller: str
    arm_local: str
    arm_remote: str
    q_local: tuple[float, ...] | None
    q_remote: tuple[float, ...] | None
    gains: dict[str, dict[str, Any]]
    human: HumanSpec
    environment: EnvironmentSpec
    local_to_remote: DirectionSpec
    remote_to_local: DirectionSpec
    policy: ReceivePolicy
    #: the ``[safety]`` table; None when absent (the simulator then runs the bare laws, the
    #: real-time sites use ``SafetyConfig()`` defaults)
    safety: SafetyConfig | None = None
    #: the ``[operator]`` table: the operator hand's coupling (``human.profile = "operator"``)
    operator: OperatorSpec = field(default_factory=OperatorSpec)
    #: where ``policy.wave_loss`` comes from: ``"default"`` (the file does not set it: the
    #: simulator's ``zero``), ``"scenario"`` (``[site] wave_loss``), ``"flag"`` (``--wave-loss``)
    #: or ``"real-time default"`` (``with_site_policy(realtime=True)`` on a scenario without it)
    wave_loss_source: str = "default"
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def for_dof(self, n: int) -> Scenario:
        """This scenario with its joint vectors fitted to an ``n``-joint arm (``fit_dof``)."""
        from dataclasses import replace

        h = self.human
        human = replace(h, offset_rad=fit_dof(h.offset_rad, n) or (),
                        amplitude_rad=fit_dof(h.amplitude_rad, n) or ())
        return replace(self, q_local=fit_dof(self.q_local, n), q_remote=fit_dof(self.q_remote, n),
                       human=human)

    def with_site_policy(self, *, tdpa: bool = False, wave_loss: str | None = None,
                         realtime: bool = False) -> Scenario:
        """A copy with TDPA switched on (``tdpa``) and/or another wave-loss handling (the
        ``--tdpa`` / ``--wave-loss`` flags); ``ReceivePolicy`` validates the choice.

        ``realtime``: for the real-time sites, which run ``site.REALTIME_WAVE_LOSS``
        (``energy-bounded``) when neither the scenario nor ``wave_loss`` sets it (the
        simulator keeps ``zero``). The choice made is in ``wave_loss_source``."""
        from dataclasses import replace

        wl: Any = self.policy.wave_loss
        src = self.wave_loss_source
        if wave_loss:
            wl, src = wave_loss, "flag"
        elif realtime and src == "default":
            wl, src = REALTIME_WAVE_LOSS, "real-time default"
        if not tdpa and src == self.wave_loss_source:
            return self
        return replace(self, policy=replace(self.policy, tdpa=tdpa or self.policy.tdpa,
                                            wave_loss=wl), wave_loss_source=src)

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (CLI flags); values are validated again."""
        from dataclasses import replace

        out = replace(self, **{k: v for k, v in changes.items() if v is not None})
        _check_run(out.duration_s, out.rate_hz, out.seed, "")
        return out


def fit_dof(values: tuple[float, ...] | None, n: int) -> tuple[float, ...] | None:
    """A scenario vector written for another DOF, truncated or zero-padded to ``n`` joints."""
    if values is None or len(values) == n:
        return values
    return tuple(values[:n]) + (0.0,) * max(0, n - len(values))


def shipped_names() -> list[str]:
    root = resources.files("teleopnet") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """Load a shipped scenario by name or a TOML file by path; one-line errors."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in name_or_path:
        if not p.is_file():
            raise ScenarioError(
                f"scenario file {name_or_path!r} not found; give a path to a .toml file or one "
                f"of: {', '.join(shipped_names())}"
            )
        text = _read(p)
        return parse_scenario(text, source=str(p), base_dir=p.resolve().parent)
    if name_or_path not in shipped_names():
        raise ScenarioError(
            f"unknown scenario {name_or_path!r}; choose one of: {', '.join(shipped_names())} "
            "or give a path to a .toml file"
        )
    res = resources.files("teleopnet") / "scenarios" / f"{name_or_path}.toml"
    with resources.as_file(res) as path:
        return parse_scenario(path.read_text(encoding="utf-8"), source=name_or_path,
                              base_dir=path.parent)


def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"cannot read scenario {str(p)!r}: {e}") from None


def parse_scenario(text: str, source: str = "<string>", base_dir: Path | None = None) -> Scenario:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML: {e}") from None
    try:
        return _build(doc, source, base_dir)
    except ScenarioError:
        raise
    except ConfigError as e:
        raise ScenarioError(f"{source}: {e}") from None


def _build(doc: dict[str, Any], source: str, base_dir: Path | None) -> Scenario:
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r}; allowed: {', '.join(sorted(TOP_KEYS))}")
    name = _get(doc, "name", str, Path(source).stem)
    duration = _num(doc, "duration_s", 8.0)
    rate = _num(doc, "rate_hz", 1000.0)
    seed = _get(doc, "seed", int, 1)
    _check_run(duration, rate, seed, "")
    arms = _table(doc, "arms")
    _only(arms, {"local", "remote"}, "arms")
    arm_l = _arm_spec(_get(arms, "local", str, "planar2", "arms"), base_dir)
    arm_r = _arm_spec(_get(arms, "remote", str, arm_l, "arms"), base_dir)
    init = _table(doc, "initial")
    _only(init, {"q_local", "q_remote"}, "initial")
    q_l = _initial_q(init.get("q_local"), "initial.q_local")
    q_r = _initial_q(init.get("q_remote"), "initial.q_remote")
    gains = _table(doc, "gains")
    for k, v in gains.items():
        if not isinstance(v, dict):
            raise ConfigError(f"gains.{k} must be a table of gain = value")
    human = _dataclass_from(HumanSpec, _table(doc, "human"), "human")
    operator = _dataclass_from(OperatorSpec, _table(doc, "operator"), "operator")
    if "operator" in doc and human.profile != "operator":
        raise ConfigError(f"[operator] is only used with [human] profile = \"operator\" (the "
                          f"profile is {human.profile!r}): remove the table or set the profile")
    env = _dataclass_from(EnvironmentSpec, _table(doc, "environment"), "environment")
    ch = _table(doc, "channel")
    _only(ch, {"local_to_remote", "remote_to_local"}, "channel")
    l2r = DirectionSpec.from_spec(_table(ch, "local_to_remote", "channel"),
                                  "channel.local_to_remote", base_dir)
    r2l = DirectionSpec.from_spec(_table(ch, "remote_to_local", "channel"),
                                  "channel.remote_to_local", base_dir)
    site = dict(_table(doc, "site"))
    dr = _dataclass_from(DelayRateConfig, site.pop("delay_rate", {}) or {}, "site.delay_rate")
    policy = _dataclass_from(ReceivePolicy, site, "site", delay_rate=dr)
    safety = (_dataclass_from(SafetyConfig, _table(doc, "safety"), "safety")
              if "safety" in doc else None)
    return Scenario(
        name=name,
        description=_get(doc, "description", str, ""),
        duration_s=duration,
        seed=seed,
        rate_hz=rate,
        controller=_get(doc, "controller", str, "pd+d"),
        arm_local=arm_l,
        arm_remote=arm_r,
        q_local=q_l,
        q_remote=q_r,
        gains={k: dict(v) for k, v in gains.items()},
        human=human,
        environment=env,
        local_to_remote=l2r,
        remote_to_local=r2l,
        policy=policy,
        safety=safety,
        operator=operator,
        wave_loss_source="scenario" if "wave_loss" in site else "default",
        source=source,
        raw=doc,
    )


def _check_run(duration: float, rate: float, seed: Any, where: str) -> None:
    pre = f"{where}: " if where else ""
    if not (math.isfinite(duration) and 0 < duration <= 3600):
        raise ConfigError(f"{pre}duration_s = {duration!r}: must be in (0, 3600] seconds")
    if not (math.isfinite(rate) and 10 <= rate <= 20000):
        raise ConfigError(f"{pre}rate_hz = {rate!r}: must be in [10, 20000]")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f"{pre}seed = {seed!r}: must be an integer >= 0")


def _arm_spec(spec: str, base_dir: Path | None) -> str:
    if spec.endswith(".urdf") and base_dir is not None and not Path(spec).is_absolute():
        return str((base_dir / spec).resolve())
    return spec


def _table(doc: dict[str, Any], key: str, where: str = "") -> dict[str, Any]:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise ConfigError(f"{_path(where, key)} must be a table, got {type(v).__name__}")
    return v


def _only(d: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )


def _path(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _get(d: dict[str, Any], key: str, typ: type, default: Any, where: str = "") -> Any:
    v = d.get(key, default)
    if typ is int and isinstance(v, bool):
        raise ConfigError(f"{_path(where, key)} = {v!r}: must be an integer")
    if not isinstance(v, typ):
        what = {int: "an integer", str: "a string"}.get(typ, typ.__name__)
        raise ConfigError(f"{_path(where, key)} = {v!r}: must be {what}")
    return v


def _num(d: dict[str, Any], key: str, default: float, where: str = "") -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{_path(where, key)} = {v!r}: must be a number")
    return float(v)


def _floats(v: Any, where: str) -> tuple[float, ...] | None:
    if v is None:
        return None
    if not isinstance(v, list) or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
    ):
        raise ConfigError(f"{where} = {v!r}: must be a list of numbers (rad)")
    out = tuple(float(x) for x in v)
    if not all(math.isfinite(x) for x in out):
        raise ConfigError(f"{where} = {v!r}: entries must be finite")
    return out


#: largest |q| accepted as an initial joint position (rad, or m for a prismatic joint): about
#: 16 turns; far beyond it the dynamics overflow (1e308 ends in a numpy RuntimeWarning and null
#: metrics) and no arm is ever started there
MAX_INITIAL_Q = 100.0


def _initial_q(v: Any, where: str) -> tuple[float, ...] | None:
    out = _floats(v, where)
    if out is not None and any(abs(x) > MAX_INITIAL_Q for x in out):
        raise ConfigError(f"{where} = {v!r}: entries must be within ±{MAX_INITIAL_Q:g} rad "
                          "(a joint position; the arm's limits are usually ±π)")
    return out


def _dataclass_from(cls: Any, table: dict[str, Any], where: str, **extra: Any) -> Any:
    """Build a frozen spec dataclass from a TOML table with type checks and one-line errors."""
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(names))}"
        )
    kwargs: dict[str, Any] = dict(extra)
    for k, v in table.items():
        default = names[k].default
        kwargs[k] = _coerce(v, default, f"{where}.{k}")
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ConfigError(f"{where}: {e}") from None


def _coerce(v: Any, default: Any, where: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(v, bool):
            raise ConfigError(f"{where} = {v!r}: must be true or false")
        return v
    if isinstance(default, int):  # bool was handled above
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{where} = {v!r}: must be an integer")
        return v
    if isinstance(default, float):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where} = {v!r}: must be a number")
        return float(v)
    if isinstance(default, str):
        if not isinstance(v, str):
            raise ConfigError(f"{where} = {v!r}: must be a string")
        return v
    if isinstance(default, tuple):
        if not isinstance(v, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
        ):
            raise ConfigError(f"{where} = {v!r}: must be a list of numbers")
        return tuple(float(x) for x in v)
    return v
