"""Pre-shared-key authentication (teleopnet.auth): key files, sign/verify, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from teleopnet.auth import MIN_KEY_BYTES, Authenticator, key_file_warning, load_key
from teleopnet.errors import ConfigError
from teleopnet.packet import Packet
from teleopnet.wire import TRAILER_BYTES, Decoder, WireError, encode, peek_header

KEY = b"0123456789abcdef0123456789abcdef"


def pkt(seq: int) -> Packet:
    return Packet(seq, seq * 1e-3, {"q": np.array([0.1, -0.2])})


def test_sign_verify_round_trip_and_trailer_layout() -> None:
    a = Authenticator(KEY)
    body = encode(pkt(7), "s", "local", 123)
    signed = a.sign(body, 123, 7)
    assert len(signed) == len(body) + TRAILER_BYTES and signed.startswith(body)
    assert a.verify(signed) == (body, 123, 7)
    # the proxy reads the header of a signed packet without the key
    assert peek_header(signed) == ("s", "local", 7, 0.007)


@pytest.mark.parametrize("i", [0, 5, -48, -40, -33, -1])
def test_any_flipped_bit_breaks_the_tag(i: int) -> None:
    a = Authenticator(KEY)
    signed = bytearray(a.sign(encode(pkt(1), "s", "local", 5), 5, 1))
    signed[i] ^= 0x80
    with pytest.raises(WireError) as ei:
        a.verify(bytes(signed))
    assert ei.value.reason == "bad_tag"


def test_another_key_and_unsigned_packets_are_refused_before_decoding() -> None:
    a, b = Authenticator(KEY), Authenticator(KEY[::-1])
    body = encode(pkt(1), "s", "local", 5)
    with pytest.raises(WireError, match="does not match the key"):
        a.verify(b.sign(body, 5, 1))
    dec = Decoder(session="s", expect_side="local", fields=("q",), n=2, auth=a)
    for data, reason in ((body, "bad_tag"), (b"\x80" * 10, "unsigned")):
        with pytest.raises(WireError) as ei:
            dec.decode(data, 0.0)
        assert ei.value.reason == reason
    # a signed garbage body: the tag is fine, the decoder still validates what it carries
    with pytest.raises(WireError) as ei:
        dec.decode(a.sign(b"\xc1garbage", 5, 1), 0.0)
    assert ei.value.reason == "not_msgpack"
    assert dec.stats.rejected_by_reason == {"bad_tag": 1, "unsigned": 1, "not_msgpack": 1}
    assert dec.decode(a.sign(body, 5, 1), 0.0).seq == 1
    with pytest.raises(WireError) as ei:  # the same signed packet again
        dec.decode(a.sign(body, 5, 1), 0.001)
    assert ei.value.reason == "replay"


def test_key_file_errors_are_one_line_and_name_the_fix(tmp_path: Path) -> None:
    cases = {
        "missing": (tmp_path / "nope.key", "no such file"),
        "empty": (tmp_path / "empty.key", "the file is empty"),
        "blank": (tmp_path / "blank.key", "the file is empty"),
        "short": (tmp_path / "short.key", f"at least {MIN_KEY_BYTES}"),
        "directory": (tmp_path, "not a regular file"),
        "huge": (tmp_path / "huge.key", "too large"),
    }
    (tmp_path / "empty.key").write_bytes(b"")
    (tmp_path / "blank.key").write_bytes(b" \n\t\n")
    (tmp_path / "short.key").write_bytes(b"abc\n")
    (tmp_path / "huge.key").write_bytes(b"x" * 100_000)
    for path, msg in cases.values():
        with pytest.raises(ConfigError) as ei:
            load_key(str(path))
        text = str(ei.value)
        assert msg in text and "\n" not in text and "openssl rand" in text


def test_a_good_key_file_and_its_permissions(tmp_path: Path) -> None:
    p = tmp_path / "teleop.key"
    p.write_text(KEY.hex() + "\n")
    p.chmod(0o600)
    assert load_key(str(p)) == KEY.hex().encode()
    assert key_file_warning(str(p)) is None
    p.chmod(0o644)
    assert "chmod 600" in (key_file_warning(str(p)) or "")


def test_site_cli_rejects_a_bad_key_file_with_one_line(tmp_path: Path) -> None:
    empty = tmp_path / "k"
    empty.write_bytes(b"")
    for path in (str(empty), str(tmp_path / "missing")):
        r = subprocess.run([sys.executable, "-m", "sites.remote", "--key-file", path,
                            "--duration", "0.1"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "--key-file" in lines[0] and "Traceback" not in r.stderr


def test_demo_checks_the_key_file_before_starting_anything(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "teleopnet.cli", "demo", "--duration", "1",
                        "--key-file", str(tmp_path / "missing.key")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "no such file" in r.stderr


def test_the_proxy_with_the_key_drops_forgeries_and_forwards_signed_bytes_untouched() -> None:
    from types import SimpleNamespace

    from netem.proxy import Proxy
    from teleopnet.scenario import load_scenario

    sc = load_scenario("push-release")
    proxy = Proxy("s", {"local_to_remote": sc.local_to_remote,
                        "remote_to_local": sc.remote_to_local}, 1, record=False)
    proxy.auth = Authenticator(KEY)
    bridge = proxy.bridges[0]
    assert bridge.src == "local"

    def sample(data: bytes) -> SimpleNamespace:
        return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: data))

    body = encode(pkt(1), "s", "local", 5)
    signed = Authenticator(KEY).sign(body, 5, 1)
    for data in (body, Authenticator(KEY[::-1]).sign(body, 5, 1), signed):
        proxy.on_sample(bridge, sample(data))
    assert bridge.rejected == 2 and bridge.rejected_by_reason == {"bad_tag": 2}
    queued = bridge.direction.pop_due(1e9)  # the scenario's 100 ms delay: all due by now
    assert [item.data for item in queued] == [signed]
