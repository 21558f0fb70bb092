"""Scenarios: TOML files naming the arms, controller, gains, human, environment, channel and run.

A scenario is looked up by name among the shipped ones (``teleopnet/scenarios/*.toml``) or read
from a path. Every table is declared once as a typed schema (:class:`ScenarioTable` here, the
site's tables in ``teleopnet.site_config``, ``[operator]`` in ``teleopnet.operator.hand``, each
law's gains by ``Gains.schema()``) and decoded by ``teleopnet.config.decode``; a bad value raises
``ScenarioError``, one line: ``<source>: <table>.<key> = <value>: <allowed> (<unit>)``. Layout::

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

import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import msgspec
import msgspec.structs
from msgspec import Meta

from netem.channel import DirectionSpec
from teleopnet.config import decode, field_name
from teleopnet.errors import ConfigError, ScenarioError
from teleopnet.operator.hand import OperatorSpec
from teleopnet.site_config import (
    REALTIME_WAVE_LOSS,
    EnvironmentSpec,
    HumanSpec,
    ReceivePolicy,
    SafetyConfig,
    WaveLoss,
)

#: largest |q| accepted as an initial joint position (rad, or m for a prismatic joint): about
#: 16 turns; far beyond it the dynamics overflow (1e308 ends in a numpy RuntimeWarning and null
#: metrics) and no arm is ever started there
MAX_INITIAL_Q = 100.0

JointPosition = Annotated[float, Meta(ge=-MAX_INITIAL_Q, le=MAX_INITIAL_Q, description=(
    "rad; a joint position, the arm's limits are usually ±π"))]


class Run(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How long, how fast and with which seed a scenario runs (the top level's keys; the
    command line's ``--duration`` / ``--seed`` / ``--rate-hz`` are checked against it too)."""

    duration_s: Annotated[float, Meta(gt=0.0, le=3600.0, description="s, simulated")] = 8.0
    #: the control rate of both sites
    rate_hz: Annotated[float, Meta(ge=10.0, le=20000.0, description="Hz")] = 1000.0
    seed: Annotated[int, Meta(ge=0, le=2**63 - 1)] = 1


class Arms(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``[arms]``: planar2 | sample6 | a URDF path (relative to the scenario file)."""

    local: str = "planar2"
    remote: str = ""  #: absent: the local arm


class Initial(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``[initial]``: the arms' initial joint positions (absent: the arm's own)."""

    q_local: tuple[JointPosition, ...] = ()
    q_remote: tuple[JointPosition, ...] = ()


class Channel(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``[channel]``: each direction's table, read by ``netem.channel.DirectionSpec``."""

    local_to_remote: dict[str, Any] = {}
    remote_to_local: dict[str, Any] = {}


class ScenarioTable(Run, frozen=True, forbid_unknown_fields=True):
    """A scenario file as msgspec decodes it: every table's schema (the layout in the module
    docstring); :func:`parse_scenario` makes it a :class:`Scenario`."""

    name: str = ""  #: absent: the file's stem
    description: str = ""
    #: the default controller (``--controller`` overrides)
    controller: str = "pd+d"
    arms: Arms = msgspec.field(default_factory=Arms)
    initial: Initial = msgspec.field(default_factory=Initial)
    #: per-controller gain overrides, ``[gains."<law>"]``: each law's ``Gains.schema()``
    gains: dict[str, Any] = {}
    human: HumanSpec = msgspec.field(default_factory=HumanSpec)
    operator: OperatorSpec = msgspec.field(default_factory=OperatorSpec)
    environment: EnvironmentSpec = msgspec.field(default_factory=EnvironmentSpec)
    channel: Channel = msgspec.field(default_factory=Channel)
    site: ReceivePolicy = msgspec.field(default_factory=ReceivePolicy)
    safety: SafetyConfig = msgspec.field(default_factory=SafetyConfig)


TOP_KEYS = frozenset(ScenarioTable.__struct_fields__)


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
        h = self.human
        human = msgspec.structs.replace(h, offset_rad=fit_dof(h.offset_rad, n) or (),
                                        amplitude_rad=fit_dof(h.amplitude_rad, n) or ())
        return replace(self, q_local=fit_dof(self.q_local, n), q_remote=fit_dof(self.q_remote, n),
                       human=human)

    def with_site_policy(self, *, tdpa: bool = False, wave_loss: str | None = None,
                         realtime: bool = False) -> Scenario:
        """A copy with TDPA switched on (``tdpa``) and/or another wave-loss handling (the
        ``--tdpa`` / ``--wave-loss`` flags); ``wave_loss`` is checked against the schema.

        ``realtime``: for the real-time sites, which run ``site.REALTIME_WAVE_LOSS``
        (``energy-bounded``) when neither the scenario nor ``wave_loss`` sets it (the
        simulator keeps ``zero``). The choice made is in ``wave_loss_source``."""
        wl: Any = self.policy.wave_loss
        src = self.wave_loss_source
        if wave_loss:
            wl, src = decode(WaveLoss, wave_loss, "site.wave_loss"), "flag"  # type: ignore[arg-type]
        elif realtime and src == "default":
            wl, src = REALTIME_WAVE_LOSS, "real-time default"
        if not tdpa and src == self.wave_loss_source:
            return self
        policy = msgspec.structs.replace(self.policy, tdpa=tdpa or self.policy.tdpa, wave_loss=wl)
        return replace(self, policy=policy, wave_loss_source=src)

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (CLI flags); values are validated again."""
        out = replace(self, **{k: v for k, v in changes.items() if v is not None})
        decode(Run, {"duration_s": out.duration_s, "rate_hz": out.rate_hz, "seed": out.seed}, "")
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
    t = decode(ScenarioTable, doc, "")
    for law, table in t.gains.items():
        decode(dict[str, Any], table, field_name("gains", law))  # each law's: its Gains.schema()
    if "operator" in doc and t.human.profile != "operator":
        raise ConfigError(f"[operator] is only used with [human] profile = \"operator\" (the "
                          f"profile is {t.human.profile!r}): remove the table or set the profile")
    given = _given(doc)
    arm_l = _arm_spec(t.arms.local, base_dir)
    return Scenario(
        name=t.name if given("name") else Path(source).stem,
        description=t.description,
        duration_s=t.duration_s,
        seed=t.seed,
        rate_hz=t.rate_hz,
        controller=t.controller,
        arm_local=arm_l,
        arm_remote=_arm_spec(t.arms.remote, base_dir) if given("arms", "remote") else arm_l,
        q_local=t.initial.q_local if given("initial", "q_local") else None,
        q_remote=t.initial.q_remote if given("initial", "q_remote") else None,
        gains={k: dict(v) for k, v in t.gains.items()},
        human=t.human,
        environment=t.environment,
        local_to_remote=DirectionSpec.from_spec(t.channel.local_to_remote,
                                                "channel.local_to_remote", base_dir),
        remote_to_local=DirectionSpec.from_spec(t.channel.remote_to_local,
                                                "channel.remote_to_local", base_dir),
        policy=t.site,
        safety=t.safety if given("safety") else None,
        operator=t.operator,
        wave_loss_source="scenario" if given("site", "wave_loss") else "default",
        source=source,
        raw=doc,
    )


def _given(doc: dict[str, Any]) -> Any:
    """``given(table, ..., key)``: whether the file sets that key (its default otherwise)."""
    def given(*path: str) -> bool:
        d: Any = doc
        for k in path:
            if not isinstance(d, dict) or k not in d:
                return False
            d = d[k]
        return True
    return given


def _arm_spec(spec: str, base_dir: Path | None) -> str:
    if spec.endswith(".urdf") and base_dir is not None and not Path(spec).is_absolute():
        return str((base_dir / spec).resolve())
    return spec
