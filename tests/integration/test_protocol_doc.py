"""docs/protocol.md is enough to interoperate: a signed operator driver, a telemetry reader and a
site-packet reader written from the page alone drive and read real sites.

Nothing here imports the project's encoders, decoders or signing code. The messages are built
and checked with plain ``msgpack``, ``hmac``, ``hashlib``, ``struct``, ``json`` and ``zenoh``,
from what the page states: its constants block (``# protocol-constants``, TOML), its message
tables (keys and types) and its worked examples. The processes are started with the
integration tests' process fixtures.

Claims:

- the page's worked examples follow from its own statements (encoding, trailer, HMAC input);
- its tables and its constants block list the same keys, reasons and QoS;
- live, over real Zenoh (teleop-remote, teleop-netem and teleop-local on ``operate``, all with
  ``--key-file``): set-points signed as the page says are accepted and drive the local arm to
  the target (seen in the signed feedback and in the site's exit summary); the same set-points
  signed with one detail changed (the domain string without its zero byte, little-endian
  epoch/seq, a hex-decoded key) are all rejected as ``bad_tag`` and never applied; a replayed
  copy is ``replay`` and an older epoch ``old_epoch``; the feedback, the site packets (signed
  over the receiver's announced nonce), the liveliness tokens and every telemetry message
  decode by the page's field lists and types.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import re
import socket
import struct
import threading
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import quote

import msgpack
import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
RATE_HZ = 50.0
TARGET = (0.9, 0.6)  # joint set-point (rad) of the accepted phase; operate starts at (0.3, 0.4)


# -- reading the page ---------------------------------------------------------------------------

def doc_text() -> str:
    return DOC.read_text(encoding="utf-8")


def fenced(info: str) -> str:
    """The body of the fenced block whose info string is ``info`` (e.g. ``text setpoint-body``)."""
    m = re.search(rf"^```{re.escape(info)}\n(.*?)^```$", doc_text(), re.M | re.S)
    assert m, f"docs/protocol.md has no ```{info} block"
    return m.group(1)


def constants() -> dict[str, Any]:
    """The page's constants block: the ```toml block that starts with ``# protocol-constants``."""
    for m in re.finditer(r"^```toml\n(.*?)^```$", doc_text(), re.M | re.S):
        if m.group(1).startswith("# protocol-constants"):
            return tomllib.loads(m.group(1))
    raise AssertionError("docs/protocol.md has no ```toml block starting # protocol-constants")


def table_after(marker: str) -> list[list[str]]:
    """The rows (cells, stripped, header and rule left out) of the first table after the first
    line that starts with ``marker``."""
    lines = doc_text().split("\n")
    at = [i for i, line in enumerate(lines) if line.startswith(marker)]
    assert at, f"docs/protocol.md has no line starting {marker!r}"
    rows: list[list[str]] = []
    for line in lines[at[0] + 1:]:
        if not line.startswith("|"):
            if rows:
                break
            continue
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        rows.append(cells)
    return rows[2:]


def code(cell: str) -> str:
    """The first code span of a cell (a key name)."""
    m = re.search(r"`([^`]+)`", cell)
    assert m, cell
    return m.group(1)


def field_types(marker: str) -> dict[str, str]:
    """key → type cell of the table after ``marker``."""
    return {code(r[0]): r[1] for r in table_after(marker)}


# -- checking values against the page's type cells ------------------------------------------

def _is_num(x: Any) -> bool:
    return type(x) in (int, float)


def _scalar_ok(phrase: str, x: Any) -> bool:
    """One alternative of a type cell: ``int``/``integer``, ``float``/``number``, ``str``/
    ``string`` (optionally with its allowed values in code spans), ``bool``, ``object``,
    ``map``, ``array of [N] T``."""
    p = phrase.strip()
    if p == "null":
        return x is None
    if p.startswith("array of"):
        elem = p.split()[-1]
        return type(x) is list and all(_scalar_ok(elem.rstrip("s"), v) for v in x)
    if p.startswith("map"):
        return type(x) is dict
    word = p.split()[0]
    values = re.findall(r"`([^`]+)`", p)
    ok = {"int": lambda v: type(v) is int, "integer": lambda v: type(v) is int,
          "float": lambda v: type(v) is float, "number": _is_num,
          "str": lambda v: type(v) is str, "string": lambda v: type(v) is str,
          "bool": lambda v: type(v) is bool, "object": lambda v: type(v) is dict}[word](x)
    return ok and (not values or x in values)


def type_ok(cell: str, x: Any) -> bool:
    return any(_scalar_ok(alt, x) for alt in cell.split("|"))


def check_object(obj: dict[str, Any], marker: str, what: str) -> None:
    """``obj`` has exactly the keys of the table after ``marker``, each of its type."""
    types = field_types(marker)
    assert set(obj) == set(types), f"{what}: keys {sorted(obj)} != the page's {sorted(types)}"
    for k, cell in types.items():
        assert type_ok(cell, obj[k]), f"{what}: {k} = {obj[k]!r} is not {cell}"


# -- the signing recipe, from the page ---------------------------------------------------------

class Signer:
    """Sign and verify as the page's "Signing" section says (its constants block); ``domain``
    and ``order`` can be changed to show that the site checks them."""

    def __init__(self, key_file_bytes: bytes, c: dict[str, Any], *,
                 domain: bytes | None = None, order: str | None = None,
                 key: bytes | None = None) -> None:
        s = c["signing"]
        self.c = s
        self.key = key if key is not None else key_file_bytes.strip(s["key_strip"].encode())
        assert not s["key_hex_decoded"] and len(self.key) >= s["key_min_bytes"]
        self.domain = domain if domain is not None else s["domain"].encode("utf-8")
        bo = order or s["byte_order"]
        self.u64 = struct.Struct({"big": ">Q", "little": "<Q"}[bo])
        assert self.u64.size == s["epoch_bytes"] == s["seq_bytes"]

    def _tag(self, parts: dict[str, bytes]) -> bytes:
        data = b"".join(parts[k] for k in self.c["mac_input"])
        return hmac.new(self.key, data, getattr(hashlib, self.c["hash"])).digest()

    def sign(self, body: bytes, epoch: int, seq: int, nonce: bytes) -> bytes:
        assert len(nonce) == self.c["nonce_bytes"]
        parts = {"domain": self.domain, "nonce": nonce, "epoch": self.u64.pack(epoch),
                 "seq": self.u64.pack(seq), "body": body}
        parts["tag"] = self._tag(parts)
        return b"".join(parts[k] for k in self.c["wire_order"])

    def verify(self, data: bytes) -> tuple[bytes, bytes, int, int]:
        """(body, nonce, epoch, seq); AssertionError if the tag does not match."""
        s = self.c
        n = s["trailer_bytes"]
        assert n == s["nonce_bytes"] + s["epoch_bytes"] + s["seq_bytes"] + s["tag_bytes"]
        assert len(data) > n, "unsigned"
        body, trailer = data[:-n], data[-n:]
        nonce = trailer[:s["nonce_bytes"]]
        i = s["nonce_bytes"]
        epoch = self.u64.unpack(trailer[i:i + 8])[0]
        seq = self.u64.unpack(trailer[i + 8:i + 16])[0]
        want = self.sign(body, epoch, seq, nonce)[-s["tag_bytes"]:]
        assert hmac.compare_digest(want, trailer[-s["tag_bytes"]:]), "bad_tag"
        return body, nonce, epoch, seq


def unpack(body: bytes, c: dict[str, Any]) -> dict[str, Any]:
    """One msgpack map under the page's limits."""
    lim = c["limits"]
    obj = msgpack.unpackb(body, raw=False, strict_map_key=True, max_bin_len=0, max_ext_len=0,
                          max_str_len=lim["max_str_bytes"], max_array_len=lim["max_array_len"],
                          max_map_len=lim["max_map_len"])
    assert type(obj) is dict
    return obj


def setpoint_body(c: dict[str, Any], session: str, epoch: int, seq: int, t: float, mode: str,
                  target: tuple[float, ...], engaged: bool) -> bytes:
    values = {"v": c["versions"]["operator"], "ses": session, "kind": "setpoint", "ep": epoch,
              "seq": seq, "t": float(t), "mode": mode, "target": [float(x) for x in target],
              "engaged": engaged}
    return msgpack.packb({k: values[k] for k in c["messages"]["setpoint"]}, use_bin_type=True)


# -- the page agrees with itself ------------------------------------------------------------------

def test_worked_examples_follow_from_the_page() -> None:
    c = constants()
    ex = c["example"]
    signer = Signer((ex["key"] + "\n").encode(), c)
    site_nonce = bytes.fromhex(ex["site_nonce"])  # the set-point's: the local site's nonce
    body = setpoint_body(c, "demo", ex["epoch"], 7, 12.5, "joint", (0.5, -0.25), True)
    assert body.hex() == fenced("text setpoint-body").strip()
    signed = signer.sign(body, ex["epoch"], 7, site_nonce)
    assert signed[len(body):].hex() == fenced("text setpoint-trailer").strip()
    assert signer.verify(signed) == (body, site_nonce, ex["epoch"], 7)
    p = {"q": [0.1, 0.2], "dq": [0.0, -0.5]}
    values = {"v": c["versions"]["wire"], "ses": "demo", "side": "local", "ep": ex["epoch"],
              "seq": 42, "t": 0.042, "p": p}
    pkt = msgpack.packb({k: values[k] for k in c["messages"]["site_packet"]}, use_bin_type=True)
    assert pkt.hex() == fenced("text site-packet-body").strip()
    trailer = signer.sign(pkt, ex["epoch"], 42, bytes.fromhex(ex["site_nonce"]))[len(pkt):]
    assert trailer.hex() == fenced("text site-packet-trailer").strip()
    # the prose states the domain string as hex and the trailer as 64 bytes
    assert c["signing"]["domain"].encode().hex() in doc_text()
    assert f"{c['signing']['trailer_bytes']}-byte trailer" in doc_text()


def test_prose_states_the_constants() -> None:
    """The constants the driver uses are stated in the prose too, not only in the block."""
    c = constants()
    lim, sig = c["limits"], c["signing"]
    prose = " ".join(doc_text().split())
    for phrase in (f"Wire version **{c['versions']['wire']}**",
                   f"Version **{c['versions']['operator']}**",
                   f"**{lim['site_packet_max_bytes']} bytes** for a site packet",
                   f"**{lim['operator_message_max_bytes']} bytes** for an operator message",
                   f"at most **{lim['max_str_bytes']} bytes** of UTF-8",
                   f"at most **{lim['max_array_len']}** elements",
                   f"at most **{lim['max_map_len']}** entries",
                   f"**sliding window of {lim['replay_window']}**",
                   f"{sig['nonce_bytes']} random bytes", "**not hex-decoded**",
                   f"signed over **{len(bytes.fromhex(sig['feedback_nonce']))} zero bytes**",
                   "Set-points** are signed over the *local* site's nonce",
                   f"at least {sig['key_min_bytes']} bytes must remain",
                   f"at most {sig['key_file_max_bytes']} bytes",
                   "BE64(x)` is `x` as an unsigned 64-bit big-endian integer"):
        assert phrase in prose, f"docs/protocol.md does not say {phrase!r}"


def test_tables_and_constants_agree() -> None:
    c = constants()
    m, t = c["messages"], c["telemetry"]
    assert [code(r[0]) for r in table_after("## Site packets")] == m["site_packet"]
    assert [code(r[0]) for r in table_after("### Set-point")] == m["setpoint"]
    assert [code(r[0]) for r in table_after("### Feedback")] == m["feedback"]
    for marker, names in (("### Site telemetry", t["site"]), ("`loop`:", t["loop"]),
                          ("`channel`:", t["channel"]), ("`energy`:", t["energy"]),
                          ("`plant`:", t["plant"]),
                          ("### Proxy telemetry", t["proxy"]),
                          ("Per direction:", t["proxy_direction"])):
        assert [code(r[0]) for r in table_after(marker)] == names, marker
    reasons = table_after("## Rejection reasons")
    assert {code(r[0]) for r in reasons if r[1]} == set(c["reasons"]["site_packet"])
    assert {code(r[0]) for r in reasons if r[2]} == set(c["reasons"]["setpoint"])
    qos = {r[0]: r for r in table_after("Publications")}
    for name, q in c["qos"].items():
        row = qos[name]
        assert row[2] == str(q["express"]).lower() and q["priority"] in row[3]
        assert q["congestion_control"] in row[4] and q["reliability"] in row[5]


# -- live: the driver and the readers against real sites --------------------------------------

class Sniffer:
    """The test's Zenoh peer: it listens on a loopback port the sites connect to, and keeps what
    arrives on the session's keys (feedback, telemetry, site packets, liveliness tokens)."""

    def __init__(self, zenoh: Any, c: dict[str, Any], session: str, endpoint: str) -> None:
        self.c, self.session, self.z = c, session, zenoh
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
        self.zs = zenoh.open(cfg)
        self.lock = threading.Lock()
        self.feedback: list[tuple[float, bytes]] = []
        self.telemetry: list[bytes] = []
        self.packets: list[bytes] = []
        self.tokens: list[str] = []
        k = c["keys"]
        self.ents: list[Any] = [
            self._sub(k["feedback"].format(session=session), self.feedback, stamp=True),
            self._sub(k["telemetry"].format(session=session, side="*"), self.telemetry)]
        self.pkt_sub = self._sub(k["site_out"].format(session=session, side="local"),
                                 self.packets, limit=50)
        self.ents.append(self.zs.liveliness().declare_subscriber(
            f"teleop/{session}/**", self._on_token, history=True))
        op = c["qos"]["operator"]
        self.pub = self.zs.declare_publisher(
            k["setpoint"].format(session=session), express=op["express"],
            priority=getattr(zenoh.Priority, op["priority"]),
            congestion_control=getattr(zenoh.CongestionControl, op["congestion_control"]),
            reliability=getattr(zenoh.Reliability, op["reliability"]))

    def _sub(self, key: str, into: list[Any], stamp: bool = False, limit: int = 0) -> Any:
        def cb(s: Any) -> None:
            data = s.payload.to_bytes()
            with self.lock:
                if not limit or len(into) < limit:
                    into.append((time.monotonic(), data) if stamp else data)
        return self.zs.declare_subscriber(key, cb)

    def _on_token(self, s: Any) -> None:
        if s.kind == self.z.SampleKind.PUT:
            with self.lock:
                self.tokens.append(str(s.key_expr))

    def close(self) -> None:
        for e in (*self.ents, self.pkt_sub, self.pub):
            e.undeclare()
        self.zs.close()


def _pace(send: Callable[[int], None], seconds: float) -> int:
    """Call ``send(k)`` at RATE_HZ for ``seconds``; the number of calls."""
    t0, k = time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        send(k)
        k += 1
        time.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
    return k


class Driver:
    """The signed operator driver: set-points built and signed from the page alone."""

    def __init__(self, sn: Sniffer, key_bytes: bytes) -> None:
        self.sn, self.c = sn, sn.c
        self.good = Signer(key_bytes, self.c)
        self.zero = bytes.fromhex(self.c["signing"]["feedback_nonce"])
        self.epoch = time.time_ns()
        self.seq = 0
        self.last = b""

    def site_nonce(self) -> bytes:
        """The local site's receiver nonce, from its nonce token (the page's key template)."""
        return bytes.fromhex(_tokens(self.sn, "nonce")["local"]["hex"])

    def put(self, target: tuple[float, ...], engaged: bool, signer: Signer | None = None,
            epoch: int | None = None, nonce: bytes | None = None) -> None:
        ep = self.epoch if epoch is None else epoch
        body = setpoint_body(self.c, self.sn.session, ep, self.seq, time.monotonic(), "joint",
                             target, engaged)
        over = self.site_nonce() if nonce is None else nonce
        self.last = (signer or self.good).sign(body, ep, self.seq, over)
        self.sn.pub.put(self.last)
        self.seq += 1

    def mutants(self, key_bytes: bytes) -> dict[str, tuple[Signer, tuple[str, ...]]]:
        """Signers that each get one stated detail wrong, and the reasons the site may give. A
        little-endian trailer still verifies (the tag covers the trailer's bytes as sent), but
        its epoch, read big-endian, is mostly centuries ahead (``range``), else it differs from
        the body's (``auth_mismatch``; no set-point was accepted before, so no ``old_epoch``)."""
        c = self.c
        dom = c["signing"]["domain"].encode()
        key = key_bytes.strip()
        return {"domain without its zero byte":
                (Signer(key_bytes, c, domain=dom.rstrip(b"\0")), ("bad_tag",)),
                "little-endian epoch and seq":
                (Signer(key_bytes, c, order="little"), ("range", "auth_mismatch")),
                "hex-decoded key":
                (Signer(key_bytes, c, key=bytes.fromhex(key.decode())), ("bad_tag",))}


def _wait(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    t_end = time.monotonic() + timeout_s
    while not pred():
        assert time.monotonic() < t_end, f"timed out waiting for {what}"
        time.sleep(0.02)


def _feedback(sn: Sniffer, signer: Signer, a: float, b: float = math.inf
              ) -> list[tuple[dict[str, Any], bytes]]:
    """The feedback that arrived in [a, b) (test clock), verified and decoded by the page."""
    c = sn.c
    with sn.lock:
        raw = [d for t, d in sn.feedback if a <= t < b]
    out = []
    for data in raw:
        body, nonce, ep, seq = signer.verify(data)
        fb = unpack(body, c)
        check_object(fb, "### Feedback", "feedback")
        assert (fb["ep"], fb["seq"]) == (ep, seq) and fb["kind"] == "feedback"
        assert fb["v"] == c["versions"]["operator"] and fb["ses"] == sn.session
        n = len(fb["tau_h"])
        assert len(fb["q"]) == len(fb["dq"]) == n and len(fb["x"]) == len(fb["force"]) == 3
        out.append((fb, nonce))
    return out


def _run_driver(sn: Sniffer, key_bytes: bytes) -> dict[str, Any]:
    """The phases of the live test; what the driver sent and when (test clock)."""
    drv = Driver(sn, key_bytes)
    marks: dict[str, float] = {}  # test's monotonic clock (the feedback's arrival stamps)
    wall: dict[str, float] = {}  # the same instants on the wall clock (telemetry's)

    def mark(name: str) -> None:
        marks[name], wall[name] = time.monotonic(), time.time()

    sent: dict[str, int] = {}
    mutants = drv.mutants(key_bytes)
    for name, (mutant, _) in mutants.items():  # wrong details first: never applied
        mark(name)
        sent[name] = _pace(lambda k, m=mutant: drv.put(TARGET, True, m), 0.4)
    name = "signed over 16 zero bytes, not the local site's nonce"
    mark(name)
    sent[name] = _pace(lambda k: drv.put(TARGET, True, nonce=drv.zero), 0.4)
    mark("good")
    sent["good"] = _pace(lambda k: drv.put(TARGET, True), 2.5)
    mark("replay")
    for _ in range(3):  # the newest accepted set-point, again
        sn.pub.put(drv.last)
        time.sleep(0.02)
    for _ in range(3):  # signed well, but an older epoch
        drv.put(TARGET, True, epoch=drv.epoch - 1)
        time.sleep(0.02)
    mark("release")
    for _ in range(3):
        drv.put((), False)
        time.sleep(0.02)
    time.sleep(0.5)
    mark("end")
    return {"marks": marks, "wall": wall, "sent": sent,
            "mutants": {**{n: why for n, (_, why) in mutants.items()},
                        name: ("stale_nonce",)}}


@pytest.mark.integration
def test_driver_and_readers_written_from_the_page(tmp_path: Path) -> None:
    zenoh = pytest.importorskip("zenoh")
    from teleopnet.process import free_tcp_port

    from ._faults import key_file
    from .conftest import Procs, unique_session

    c = constants()
    session = unique_session("protocol")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    key_path = key_file(tmp_path)
    key_bytes = Path(key_path).read_bytes()
    sn = Sniffer(zenoh, c, session, endpoint)
    procs = Procs(tmp_path)
    try:
        common = ["--session", session, "--connect", endpoint, "--scenario", "operate",
                  "--key-file", key_path]
        procs.start("remote", "sites.remote", common)
        procs.start("proxy", "netem.proxy", common)
        procs.start("local", "sites.local", [*common, "--wait-peer", "15"])
        _wait(lambda: bool(sn.feedback), 30, "the local site's feedback")
        _wait(lambda: "local" in _tokens(sn, "nonce"), 10, "the local site's nonce token")
        run = _run_driver(sn, key_bytes)
    finally:
        codes = procs.stop()
        left = procs.leftovers()
        sn.close()
    assert not left, f"process groups left running: {left}"
    assert codes == {"remote": 0, "proxy": 0, "local": 0}, codes
    summaries = {p.name: p.summary for p in procs.procs}
    _check_driver(sn, key_bytes, run, summaries["local"])
    _check_tokens_and_packets(sn, key_bytes)
    _check_telemetry(sn, run)


def _check_driver(sn: Sniffer, key_bytes: bytes, run: dict[str, Any], local: Any) -> None:
    signer, marks, sent = Signer(key_bytes, sn.c), run["marks"], run["sent"]
    op = local["operator"]
    by = op["setpoints_rejected_by_reason"]
    print(f"driver sent {sent}; the local site accepted {op['setpoints_accepted']}, rejected {by}")
    want: dict[tuple[str, ...], int] = {}
    for name, whys in run["mutants"].items():
        want[whys] = want.get(whys, 0) + sent[name]
    # every mutant is refused with its reasons (Zenoh may drop a few on a loaded host), and
    # nothing else is refused
    for whys, n in want.items():
        assert 0.8 * n <= sum(by.get(w, 0) for w in whys) <= n, (whys, n, by)
    assert set(by) <= {*(w for ws in want for w in ws), "replay", "late", "old_epoch"}, by
    assert 1 <= by.get("replay", 0) <= 3 and 1 <= by.get("old_epoch", 0) <= 3, by
    assert 0.8 * (sent["good"] + 3) <= op["setpoints_accepted"] <= sent["good"] + 3, op
    zero = bytes.fromhex(sn.c["signing"]["feedback_nonce"])
    for m in run["mutants"]:  # while a mutant published, the hand never took hold
        nxt = list(marks)[list(marks).index(m) + 1]
        fbs = _feedback(sn, signer, marks[m], marks[nxt])
        assert fbs and not any(fb["engaged"] for fb, _ in fbs), m
    held = _feedback(sn, signer, marks["good"] + 1.5, marks["replay"])
    assert held and all(fb["engaged"] and fb["mode"] == "joint" and nonce == zero
                        for fb, nonce in held)
    last = held[-1][0]
    assert all(abs(a - b) < 0.05 for a, b in zip(last["target"], TARGET, strict=True)), last
    assert all(abs(a - b) < 0.1 for a, b in zip(last["q"], TARGET, strict=True)), last
    after = _feedback(sn, signer, marks["release"] + 0.3, marks["end"])
    assert after and not any(fb["engaged"] for fb, _ in after)
    assert all(fb["force"] == [0.0, 0.0, 0.0] and fb["target"] == [] for fb, _ in after)


def _tokens(sn: Sniffer, kind: str) -> dict[str, dict[str, str]]:
    """side → the chunks of its ``kind`` token (``alive``, ``nonce``), matched against the
    page's key template."""
    pattern = re.escape(sn.c["keys"][kind]).replace(r"\{session\}", re.escape(sn.session))
    pattern = re.sub(r"\\\{(\w+)\\\}", r"(?P<\1>[^/]+)", pattern)
    with sn.lock:
        keys = list(sn.tokens)
    found = {}
    for k in keys:
        m = re.fullmatch(pattern, k)
        if m:
            found[m["side"]] = m.groupdict()
    return found


def _check_tokens_and_packets(sn: Sniffer, key_bytes: bytes) -> None:
    c = sn.c
    assert re.fullmatch(c["keys"]["session_pattern"], sn.session)
    alive = _tokens(sn, "alive")
    assert set(alive) == {"local", "remote", "proxy"}, alive
    host = quote(socket.gethostname(), safe="") or "%00"
    for a in alive.values():
        assert a["host"] == host and a["start_ns"].isdigit() and a["pid"].isdigit(), a
        assert re.fullmatch(r"[0-9a-f]+", a["zid"]), a
    nonces = _tokens(sn, "nonce")
    assert set(nonces) == {"local", "remote"}, nonces
    for side, n in nonces.items():  # the nonce token's epoch is the site's epoch
        assert n["epoch"] == alive[side]["start_ns"] and re.fullmatch(r"[0-9a-f]{32}", n["hex"])
    signer = Signer(key_bytes, c)
    with sn.lock:
        packets = list(sn.packets)
    assert packets, "no packet of the local site was seen"
    types = field_types("## Site packets")
    for data in packets:  # signed over the remote's announced nonce, epoch as the local's token
        body, nonce, ep, seq = signer.verify(data)
        pkt = unpack(body, c)
        assert set(pkt) == set(types) and all(type_ok(types[k], pkt[k]) for k in types)
        assert pkt["v"] == c["versions"]["wire"] and pkt["side"] == "local"
        assert (pkt["ep"], pkt["seq"]) == (ep, seq) and str(ep) == alive["local"]["start_ns"]
        assert nonce.hex() == nonces["remote"]["hex"]
        assert sorted(pkt["p"]) == _payload_names("pd+d")
    # one number: the local's epoch is its packets' ep, its feedback's ep and its token's
    assert {fb["ep"] for fb, _ in _feedback(sn, signer, 0.0)} == {int(alive["local"]["start_ns"])}
    for side in ("local", "remote", "proxy"):  # the token's pid is the telemetry's
        assert {m["pid"] for m in _telemetry(sn, side)} == {int(alive[side]["pid"])}, side


def _payload_names(controller: str) -> list[str]:
    for row in table_after("The payload names, by controller (`--tdpa` adds the vector "
                           "`tdpa_E`, the port's input energy"):
        if f"`{controller}`" in row[0]:
            return sorted(re.findall(r"`([^`]+)`", row[1]))
    raise AssertionError(f"no payload row for {controller}")


def _telemetry(sn: Sniffer, kind_or_side: str) -> list[dict[str, Any]]:
    with sn.lock:
        msgs = [json.loads(b) for b in sn.telemetry]
    return [m for m in msgs if kind_or_side in (m.get("side"), m.get("kind"))]


def _check_telemetry(sn: Sniffer, run: dict[str, Any]) -> None:
    """Every telemetry message decodes by the page's field lists and types."""
    t = sn.c["telemetry"]
    for side in ("local", "remote"):
        msgs = _telemetry(sn, side)
        assert len(msgs) > 20, (side, len(msgs))
        for m in msgs:
            check_object(m, "### Site telemetry", f"{side} telemetry")
            check_object(m["loop"], "`loop`:", "loop")
            check_object(m["channel"], "`channel`:", "channel")
            check_object(m["energy"], "`energy`:", "energy")
            if m["plant"] is not None:  # (an external plant: not in this run)
                check_object(m["plant"], "`plant`:", "plant")
            assert m["kind"] == "site" and m["state"] in t["states"]
            assert len(m["q"]) == len(m["dq"]) == len(m["tau"]) == len(m["tau_ext"])
        assert [m["t_s"] for m in msgs] == sorted(m["t_s"] for m in msgs)
    proxy = _telemetry(sn, "proxy")
    assert proxy, "no proxy telemetry"
    for m in proxy:
        check_object(m, "### Proxy telemetry", "proxy telemetry")
        assert set(m["directions"]) == {"local_to_remote", "remote_to_local"}
        for d in m["directions"].values():
            check_object(d, "Per direction:", "proxy direction")
    # the local's telemetry saw the hand: τ_h while the driver held the arm, none after
    wall = run["wall"]
    loc = _telemetry(sn, "local")

    def between(a: float, b: float) -> list[dict[str, Any]]:
        return [m for m in loc if a <= m["wall_unix_s"] < b]

    before = between(wall[next(iter(run["mutants"]))], wall["good"])
    assert before and all(m["tau_ext"] == [0.0, 0.0] for m in before)
    held = between(wall["good"] + 0.5, wall["replay"])
    assert held and max(max(abs(x) for x in m["tau_ext"]) for m in held) > 0.1
    after = between(wall["release"] + 0.3, wall["end"])
    assert after and all(m["tau_ext"] == [0.0, 0.0] for m in after), after[-1]["tau_ext"]

