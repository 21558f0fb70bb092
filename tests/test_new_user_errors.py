"""What a new user hits first (issue 13, part 7): each case is one line on stderr naming the
problem and the fix, exit status 2, no traceback, and nothing left behind (no output directory,
no ``teleop-demo-*`` folder in the temp directory)."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from teleopnet.auth import Authenticator
from teleopnet.packet import Packet
from teleopnet.wire import Decoder, WireError, encode

ROOT = Path(__file__).resolve().parents[1]


def run(*argv: str, tmp: Path, module: str = "teleopnet.cli", timeout: float = 120
        ) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "TMPDIR": str(tmp / "tmpdir")}
    (tmp / "tmpdir").mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True,
                          timeout=timeout, cwd=tmp, env=env, stdin=subprocess.DEVNULL)


def one_line_error(out: subprocess.CompletedProcess[str], needle: str, tmp: Path) -> str:
    """Exit 2, one line on stderr containing ``needle`` (after argparse's usage lines), no
    traceback, and no demo folder left in the temp directory."""
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    errs = [ln for ln in out.stderr.splitlines() if "error:" in ln]
    assert len(errs) == 1, out.stderr
    assert needle in errs[0], errs[0]
    assert not list((tmp / "tmpdir").glob("teleop-demo-*"))
    return errs[0]


# -- --zenoh-config ---------------------------------------------------------------------------

def test_demo_zenoh_config_missing_file(tmp_path: Path) -> None:
    out = run("demo", "--duration", "1", "--no-dash", "--zenoh-config", "nope.json5", tmp=tmp_path)
    one_line_error(out, "--zenoh-config 'nope.json5': no such file", tmp_path)


def test_demo_zenoh_config_invalid_file(tmp_path: Path) -> None:
    (tmp_path / "bad.json5").write_text("{ listen: [ nope\n")
    out = run("demo", "--duration", "1", "--no-dash", "--zenoh-config", "bad.json5", tmp=tmp_path)
    one_line_error(out, "--zenoh-config 'bad.json5'", tmp_path)


def test_demo_remote_start_failure_is_one_line(tmp_path: Path) -> None:
    """A file Zenoh parses but cannot open a session with (client mode, no router): the remote
    fails at start; the demo reports its stderr (this path raised 'flush of closed file')."""
    (tmp_path / "client.json5").write_text('{ mode: "client" }\n')
    out = run("demo", "--duration", "1", "--no-dash", "--zenoh-config", "client.json5",
              "--session", f"nue-{os.getpid()}", tmp=tmp_path)
    line = one_line_error(out, "teleop-remote exited with status 2 before it was ready", tmp_path)
    assert "flush of closed file" not in line


# -- output directories -----------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["--record", "--log-dir"])
def test_demo_output_dir_under_a_file(tmp_path: Path, flag: str) -> None:
    (tmp_path / "afile").write_text("x")
    out = run("demo", "--duration", "1", "--no-dash", flag, "afile/sub", tmp=tmp_path)
    one_line_error(out, f"{flag} 'afile/sub': cannot create it under", tmp_path)
    out = run("demo", "--duration", "1", "--no-dash", flag, "afile", tmp=tmp_path)
    one_line_error(out, f"{flag} 'afile': is a file, not a directory", tmp_path)


@pytest.mark.parametrize("flag", ["--record", "--log-dir"])
def test_demo_output_dir_not_creatable(tmp_path: Path, flag: str) -> None:
    target = "/proc/teleop-not-creatable/x"  # /proc refuses new entries, even to root
    out = run("demo", "--duration", "1", "--no-dash", flag, target, tmp=tmp_path)
    one_line_error(out, f"{flag} '{target}': cannot create", tmp_path)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("rec")
    out = subprocess.run([sys.executable, "-m", "teleopnet.cli", "sim", "--duration", "3",
                          "--record", str(d / "sim.mcap"), "--json"], capture_output=True,
                         text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return d / "sim.mcap"


def test_report_out_under_a_file_or_not_creatable(tmp_path: Path, recording: Path) -> None:
    (tmp_path / "afile").write_text("x")
    out = run("report", str(recording), "--out", "afile/sub", tmp=tmp_path)
    one_line_error(out, "--out 'afile/sub': cannot create it under", tmp_path)
    out = run("report", str(recording), "--out", "/proc/teleop-nope/x", tmp=tmp_path)
    one_line_error(out, "--out '/proc/teleop-nope/x': cannot create", tmp_path)


# -- corrupted recordings -----------------------------------------------------------------------

def _damage(src: Path, dst: Path, at: int) -> None:
    data = bytearray(src.read_bytes())
    for i in range(at, at + 64):
        data[i] ^= 0x5A
    dst.write_bytes(bytes(data))


def test_report_on_a_corrupt_recording_says_where(tmp_path: Path, recording: Path) -> None:
    size = recording.stat().st_size
    head = tmp_path / "head.mcap"
    _damage(recording, head, 200)  # the run metadata: nothing readable before it
    out = run("report", str(head), "--out", "r1", tmp=tmp_path)
    line = one_line_error(out, "is corrupt at byte", tmp_path)
    assert re.search(rf"corrupt at byte \d+ of {size} \(\w+ record", line), line
    assert not (tmp_path / "r1").exists()  # nothing left behind
    mid = tmp_path / "mid.mcap"
    _damage(recording, mid, size // 3)  # inside a chunk: the chunks before it are reported
    out = run("report", str(mid), "--out", "r2", tmp=tmp_path)
    assert out.returncode == 0, out.stderr
    warn = [ln for ln in out.stderr.splitlines() if "corrupt" in ln]
    assert len(warn) == 1 and re.search(rf"at byte \d+ of {size} \(Chunk record", warn[0]), warn
    assert "cut short" not in out.stderr
    assert (tmp_path / "r2" / "metrics.json").is_file()


def test_report_on_a_cut_short_recording_is_not_called_corrupt(tmp_path: Path,
                                                                recording: Path) -> None:
    cut = tmp_path / "cut.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    out = run("report", str(cut), "--out", "r", tmp=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "cut short" in out.stderr and "corrupt" not in out.stderr


# -- bounds, consistent across commands -------------------------------------------------------

@pytest.mark.parametrize(("module", "argv", "needle"), [
    ("teleopnet.cli", ["sim", "--duration", "1e12"], "must be in (0, 3600] simulated seconds"),
    ("teleopnet.cli", ["demo", "--duration", "1e12"], "must be in (0, 86400] seconds"),
    ("sites.local", ["--duration", "1e12"], "must be in (0, 86400] seconds"),
    ("sites.remote", ["--duration", "1e12"], "must be in (0, 86400] seconds"),
    ("netem.proxy", ["--duration", "1e12"], "must be in (0, 86400] seconds"),
    ("sites.local", ["--telemetry-hz", "1e9"], "must be in [0, 1000] Hz"),
    ("netem.proxy", ["--telemetry-hz", "1e9"], "must be in [0, 1000] Hz"),
    ("teleopnet.cli", ["demo", "--rate-hz", "1e9"], "must be in [10, 20000] Hz"),
    ("sites.local", ["--rate-hz", "1e9"], "must be in [10, 20000] Hz"),
    ("teleopnet.cli", ["table1", "--jobs", "1000"], "must be in [1, "),
])
def test_bounds(tmp_path: Path, module: str, argv: list[str], needle: str) -> None:
    out = run(*argv, module=module, tmp=tmp_path)
    line = one_line_error(out, needle, tmp_path)
    assert "override" not in line


def test_demo_unknown_flag_names_the_demo_help(tmp_path: Path) -> None:
    out = run("demo", "--bogus", tmp=tmp_path)
    one_line_error(out, "teleop demo: error: unrecognized arguments: --bogus", tmp_path)
    assert out.stderr == ("teleop demo: error: unrecognized arguments: --bogus "
                          "(see teleop demo --help)\n")


# -- every console script: a bad flag value is one line, no usage block (issue 22) ------------

#: per console script (pyproject's [project.scripts]): a bad value of one of its flags
BAD_FLAG = {
    "teleop": (["demo", "--delay-ms", "-5"], "teleop demo"),
    "teleop-local": (["--telemetry-hz", "-1"], "teleop-local"),
    "teleop-remote": (["--rate-hz", "1e9"], "teleop-remote"),
    "teleop-netem": (["--delay-ms", "-5"], "teleop-netem"),
    "teleop-dash": (["--refresh-hz", "x"], "teleop-dash"),
    "teleop-view": (["--port", "x"], "teleop-view"),
    "teleop-ros2": (["--poll-hz", "-1"], "teleop-ros2"),
    "teleop-plant": (["--hold-timeout-s", "-1"], "teleop-plant"),
}


def _console_scripts() -> dict[str, str]:
    import tomllib

    with (ROOT / "pyproject.toml").open("rb") as f:
        return dict(tomllib.load(f)["project"]["scripts"])


def test_every_console_script_has_a_bad_flag_case() -> None:
    assert set(_console_scripts()) == set(BAD_FLAG)


@pytest.mark.parametrize("script", sorted(BAD_FLAG))
def test_bad_flag_value_is_one_line_naming_help(tmp_path: Path, script: str) -> None:
    """The console script's own entry point (``module:function`` as pip installs it): exactly one
    stderr line, ``<prog>: error: <message> (see <prog> --help)``, exit status 2."""
    module, func = _console_scripts()[script].split(":")
    argv, prog = BAD_FLAG[script]
    code = f"import sys; from {module} import {func}; sys.exit({func}())"
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"{prog}: error: argument {argv[-2]}"), lines[0]
    assert lines[0].endswith(f"(see {prog} --help)"), lines[0]


def test_teleop_subcommand_errors_name_the_subcommand_help(tmp_path: Path) -> None:
    for argv, prog in ((["sim", "--duration", "-1"], "teleop sim"),
                       (["view", "--port", "99999"], "teleop view"),
                       (["bogus"], "teleop")):
        out = run(*argv, tmp=tmp_path)
        assert out.returncode == 2 and len(out.stderr.splitlines()) == 1, out.stderr
        assert out.stderr.startswith(f"{prog}: error: ") and \
            out.stderr.rstrip().endswith(f"(see {prog} --help)"), out.stderr


# -- scenario and arm values ------------------------------------------------------------------

def test_initial_q_far_out_is_rejected(tmp_path: Path) -> None:
    (tmp_path / "far.toml").write_text("[initial]\nq_local = [1e308, 0.0]\n")
    out = run("sim", "--scenario", "far.toml", "--json", tmp=tmp_path)
    one_line_error(out, "initial.q_local[0] = 1e+308: must be in [-100, 100] (rad", tmp_path)
    assert "RuntimeWarning" not in out.stderr and out.stdout == ""


@pytest.mark.parametrize(("table", "needle"), [
    ("stiffness = -1",
     "environment.stiffness = -1: must be >= 0 (N·m/rad on a joint-wall, N/m on a plane)"),
    ("kind = 'joint-wall'\njoint = 5", "environment.joint = 5: the arm has joints 0..1"),
])
def test_a_bad_environment_is_one_line(tmp_path: Path, table: str, needle: str) -> None:
    """The schema's bound (at parse time) and the arm's (the joint, when the run builds the
    wall) alike."""
    (tmp_path / "wall.toml").write_text(f"[environment]\n{table}\n")
    out = run("sim", "--scenario", "wall.toml", "--duration", "0.1", "--json", tmp=tmp_path)
    one_line_error(out, needle, tmp_path)
    assert out.stdout == ""


def test_urdf_with_a_negative_mass_is_rejected(tmp_path: Path) -> None:
    xml = (ROOT / "teleopnet" / "data" / "planar2.urdf").read_text()
    bad, n = re.subn(r'<mass value="([0-9.]+)"', r'<mass value="-\1"', xml, count=1)
    assert n == 1
    (tmp_path / "neg.urdf").write_text(bad)
    out = run("sim", "--arm", "neg.urdf", "--duration", "1", "--json", tmp=tmp_path)
    one_line_error(out, "has mass -1 kg", tmp_path)


# -- a key on one side only -------------------------------------------------------------------

def _packet(auth: Authenticator | None) -> bytes:
    import numpy as np

    data = encode(Packet(0, 0.0, {"q": np.zeros(2), "dq": np.zeros(2)}), "s", "local")
    return auth.sign(data, 1, 0) if auth is not None else data


def test_key_on_one_side_names_key_file() -> None:
    auth = Authenticator(b"k" * 32)
    plain = Decoder(session="s", expect_side="local", fields=("q", "dq"), n=2)
    with pytest.raises(WireError) as e:
        plain.decode(_packet(auth), 0.0)
    assert e.value.reason == "signed"
    assert "the peer signs its packets" in str(e.value) and "--key-file" in str(e.value)
    keyed = Decoder(session="s", expect_side="local", fields=("q", "dq"), n=2, auth=auth)
    with pytest.raises(WireError) as e:
        keyed.decode(_packet(None), 0.0)
    assert e.value.reason == "bad_tag"
    assert "the peer does not sign its packets" in str(e.value)
    assert "--key-file" in str(e.value)
    forged = bytearray(_packet(auth))
    forged[3] ^= 1
    keyed2 = Decoder(session="s", expect_side="local", fields=("q", "dq"), n=2, auth=auth)
    with pytest.raises(WireError) as e:
        keyed2.decode(bytes(forged), 0.0)
    assert "does not sign" not in str(e.value)  # a forgery is not called an unsigned peer


# -- the summary fits 80 columns ---------------------------------------------------------------

def test_demo_summary_fits_80_columns() -> None:
    from rich.console import Console

    from teleopnet.demo_print import print_summary as _print_summary

    site = {"ticks": 3_600_000, "late_ticks": 43_000, "skipped_ticks": 22_000,
            "period_jitter_p50_us": 18.2, "period_jitter_p99_us": 648.1,
            "period_jitter_max_us": 153_880.0, "cpu_percent": 35.8}
    ch = {"sent": 3_600_000, "delivered": 3_599_871, "dropped": 100_000, "rejected": 12_345,
          "one_way_delay_p50_ms": 100.5, "one_way_delay_p99_ms": 1102.5,
          "tdot_rms_error": 0.00568}
    s = {"controller": "scattering-tracking-vtd", "scenario": "push-release-wrong-model-vtd",
         "session": "demo", "sites": {"local": site, "remote": site},
         "channel": {"local_to_remote": ch, "remote_to_local": ch},
         "final_position_error": 1.835e-15, "rms_position_error": 0.1132,
         "channel_energy_min": -0.0123, "proxy": {"cpu_percent": 45.3}}
    buf = io.StringIO()
    _print_summary(Console(file=buf, width=80), s)
    text = buf.getvalue()
    lines = text.splitlines()
    assert max(len(ln) for ln in lines) <= 80
    assert "…" not in text  # nothing truncated
    for heading in ("ticks", "> 1 ms", "skipped", "p50 µs", "p99 µs", "max µs", "CPU %", "sent",
                    "delivered", "dropped", "rejected", "p50 ms", "p99 ms", "error"):
        assert heading in text
    rows = [ln for ln in lines if ln.startswith(("local ", "remote ", "local→", "remote→"))]
    assert len(rows) == 4  # one line per row: nothing wrapped
    assert all("3600000" in r for r in rows)


def test_demo_summary_says_what_the_sites_did_with_lost_waves() -> None:
    """A wave law's summary names the wave-loss mode, where it came from and its counts (the
    ``--json`` had them; the text did not); a law without waves prints no such line."""
    from rich.console import Console

    from teleopnet.demo_print import print_summary as _print_summary

    def site(lost: int, scaled: int) -> dict[str, object]:
        return {"ticks": 1000, "late_ticks": 0, "skipped_ticks": 0, "period_jitter_p50_us": 1.0,
                "period_jitter_p99_us": 2.0, "period_jitter_max_us": 3.0, "cpu_percent": 30.0,
                "wave_loss": "energy-bounded", "wave_loss_source": "real-time default",
                "waves_lost_ticks": lost, "waves_scaled_ticks": scaled}

    def text(waves: bool) -> str:  # a wave law's summary has no channel energy without logs
        s = {"controller": "scattering", "scenario": "lossy", "session": "demo",
             "sites": {"local": site(17, 4), "remote": site(23, 6)}, "channel": {},
             "final_position_error": 0.01, "rms_position_error": 0.02,
             "channel_energy_min": None, "has_channel_energy": waves,
             "proxy": {"cpu_percent": 40.0}}
        buf = io.StringIO()
        _print_summary(Console(file=buf, width=80), s)
        return buf.getvalue()

    out = text(True)
    assert "lost waves: energy-bounded (real-time default)" in out
    assert "17 / 23" in out and "4 / 6" in out
    assert max(len(ln) for ln in out.splitlines()) <= 80
    assert "lost waves" not in text(False)


# -- the summary's legend, and what the demo and the report count (issue 22) ------------------

def _summary(has_E: bool, energy: float | None) -> dict[str, object]:
    site = {"ticks": 8000, "late_ticks": 43, "skipped_ticks": 0, "period_jitter_p50_us": 18.0,
            "period_jitter_p99_us": 600.0, "period_jitter_max_us": 5000.0, "cpu_percent": 35.0}
    ch = {"sent": 5807, "delivered": 5400, "dropped": 0, "rejected": 0,
          "one_way_delay_p50_ms": 100.5, "one_way_delay_p99_ms": 102.5, "tdot_rms_error": 0.005}
    return {"controller": "pd+d", "scenario": "push-release", "session": "demo",
            "sites": {"local": site, "remote": {**site, "ticks": 10000, "late_ticks": 2500}},
            "channel": {"local_to_remote": ch, "remote_to_local": ch},
            "final_position_error": 0.001, "rms_position_error": 0.1,
            "channel_energy_min": energy, "has_channel_energy": has_E,
            "proxy": {"cpu_percent": 40.0}}


def _printed(s: dict[str, object]) -> list[str]:
    from rich.console import Console

    from teleopnet.demo_print import print_summary as _print_summary

    buf = io.StringIO()
    _print_summary(Console(file=buf, width=80), s)
    return buf.getvalue().splitlines()


def test_demo_summary_ends_with_a_three_line_legend() -> None:
    lines = _printed(_summary(False, None))
    assert max(len(ln) for ln in lines) <= 80
    legend = lines[-3:]
    assert legend[0].startswith("delivered < sent, 0 dropped:")
    assert "in flight at stop" in legend[0] and "before the peer was up" in legend[0]
    assert legend[1].startswith("Ṫ RMS error:") and "estimate" in legend[1]
    # the share of ticks > 1 ms late, per site: 43 of 8000, 2500 of 10000
    assert legend[2].startswith("late: ticks that woke > 1 ms after their deadline")
    assert legend[2].endswith("local 0.54 %, remote 25.0 %"), legend[2]


def test_min_channel_energy_of_a_law_without_waves_is_na() -> None:
    text = "\n".join(_printed(_summary(False, None)))
    assert "min channel energy n/a (no wave channel)" in text
    assert "— J" not in text
    wave = "\n".join(_printed(_summary(True, -0.0123)))
    assert "min channel energy -0.0123 J" in wave and "n/a" not in wave


def test_demo_json_keeps_the_local_operator_block(tmp_path: Path) -> None:
    from teleopnet.demo_analysis import analyze

    op = {"setpoints": 120, "rejected": 0, "engaged_s": 3.5}
    out = analyze(tmp_path / "no.npz", tmp_path / "no.npz", None,
                  {"teleop-local": {"ticks": 10, "sent": 10, "operator": op},
                   "teleop-remote": {"ticks": 12, "sent": 12}}, None, False)
    assert out["sites"]["local"]["operator"] == op
    assert out["sites"]["remote"]["operator"] is None


def test_report_counts_packets_as_the_demo_does(tmp_path: Path) -> None:
    """The same run's exit summaries: the report's packets per direction are the demo's channel
    counts (the sender's sent, the receiver's delivered); the proxy's own count of what reached
    it (fewer: the remote sends before the proxy is up) is proxy_received."""
    from types import SimpleNamespace

    from teleopnet.demo_analysis import analyze
    from teleopnet.report import Run, packet_counts

    local = {"ticks": 5500, "sent": 5500, "received": 5300, "rejected": 0}
    remote = {"ticks": 5807, "sent": 5807, "received": 5350, "rejected": 0}
    proxy = {"directions": {
        "local_to_remote": {"sent": 5480, "dropped": 0, "duplicated": 0, "delivered": 5370},
        "remote_to_local": {"sent": 5413, "dropped": 0, "duplicated": 0, "delivered": 5310}}}
    demo = analyze(tmp_path / "no.npz", tmp_path / "no.npz", None,
                   {"teleop-local": local, "teleop-remote": remote, "teleop-netem": proxy},
                   None, False)["channel"]
    run = Run(name="r", sides={"local": SimpleNamespace(summary=local),  # type: ignore[dict-item]
                               "remote": SimpleNamespace(summary=remote)},  # type: ignore[dict-item]
              proxy_summary=proxy)
    rep = packet_counts(run)
    for direction, ch in demo.items():
        for k in ("sent", "delivered", "dropped", "duplicated", "proxy_received",
                  "proxy_released"):
            assert rep[direction][k] == ch[k], (direction, k)
    assert rep["remote_to_local"]["sent"] == 5807
    assert rep["remote_to_local"]["proxy_received"] == 5413
