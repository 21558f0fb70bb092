"""Zenoh's own transport security through ``--zenoh-config`` (issue 6, item 5): TLS, mutual TLS
(a peer without a certificate, or with one from another CA, is refused) and user/password
authentication. Certificates are made with ``openssl`` in a temporary directory; every case runs
the loopback demo (remote, proxy, local) or a short remote + local pair over 127.0.0.1."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from teleopnet.demo import run_demo
from teleopnet.demo_supervise import DemoOptions
from teleopnet.process import free_tcp_port

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command"),
]


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_ca(d: Path, name: str) -> None:
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
            "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2", "-subj",
            f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE", "-addext",
            "keyUsage=critical,keyCertSign,cRLSign", cwd=d)


def make_cert(d: Path, name: str, ca: str) -> None:
    """A certificate for 127.0.0.1 / localhost, usable as TLS server and client."""
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n"
                               "extendedKeyUsage=serverAuth,clientAuth\n"
                               "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\n")
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout",
            f"{name}.key", "-out", f"{name}.csr", "-subj", "/CN=localhost", cwd=d)
    openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
            "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", "ext.cnf", cwd=d)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("pki")
    make_ca(d, "ca")
    make_cert(d, "node", "ca")
    make_ca(d, "other-ca")
    make_cert(d, "stranger", "other-ca")  # valid, but from a CA the sites do not trust
    return d


def write_config(path: Path, cfg: dict[str, Any]) -> str:
    path.write_text(json.dumps(cfg, indent=2))  # JSON is JSON5
    return str(path)


def tls_config(pki: Path, *, mtls: bool, cert: str | None = "node", ca: str = "ca"
               ) -> dict[str, Any]:
    tls: dict[str, Any] = {"root_ca_certificate": str(pki / f"{ca}.pem")}
    if cert is not None:
        tls.update(listen_private_key=str(pki / f"{cert}.key"),
                   listen_certificate=str(pki / f"{cert}.pem"))
        if mtls:
            tls.update(connect_private_key=str(pki / f"{cert}.key"),
                       connect_certificate=str(pki / f"{cert}.pem"))
    if mtls and cert is not None:  # (a peer without a certificate is a plain TLS client)
        tls["enable_mtls"] = True
    # every peer listens on TLS only (an ephemeral loopback port: the gossip meshes them)
    return {"listen": {"endpoints": ["tls/127.0.0.1:0"] if cert else []},
            "transport": {"link": {"tls": tls}}}


def demo(tmp: Path, cfg_path: str, proto: str, tag: str) -> dict[str, Any]:
    o = DemoOptions(duration_s=3.0, session=f"sec-{tag}-{os.getpid()}", zenoh_config=cfg_path,
                    listen=[f"{proto}/127.0.0.1:{free_tcp_port()}"], log_dir=str(tmp / tag))
    res = run_demo(o)
    assert res.exit_codes == {"teleop-local": 0, "teleop-netem": 0, "teleop-remote": 0}
    return res.summary


def assert_coupled(summary: dict[str, Any]) -> None:
    for d in ("local_to_remote", "remote_to_local"):
        ch = summary["channel"][d]
        assert ch["delivered"] >= 1500 and ch["rejected"] == 0, (d, ch)


def pair_local(procs: Any, cfg: str, endpoint: str, name: str, session: str) -> dict[str, Any]:
    """A short teleop-local --direct against the running remote; its exit summary."""
    p = procs.start(name, "sites.local", ["--zenoh-config", cfg, "--connect", endpoint,
                                          "--direct", "--session", session, "--duration", "2",
                                          "--telemetry-hz", "0"])
    p.popen.wait(60)
    assert p.stop() == 0, p.stderr_tail()
    assert p.summary is not None
    return dict(p.summary)


def test_tls_demo(pki: Path, tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "tls.json5", tls_config(pki, mtls=False))
    assert_coupled(demo(tmp_path, cfg, "tls", "tls"))


def test_mtls_demo_and_peers_without_a_trusted_certificate_are_refused(
        pki: Path, tmp_path: Path, procs: Any) -> None:
    cfg = write_config(tmp_path / "mtls.json5", tls_config(pki, mtls=True))
    assert_coupled(demo(tmp_path, cfg, "tls", "mtls"))
    # a remote that accepts mTLS only; locals with no certificate / another CA's / ours
    session = f"mtls-pair-{os.getpid()}"
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    remote_cfg = write_config(tmp_path / "remote.json5",
                              {**tls_config(pki, mtls=True), "listen": {"endpoints": [ep]}})
    procs.start("remote", "sites.remote", ["--zenoh-config", remote_cfg, "--direct",
                                           "--session", session, "--telemetry-hz", "0"])
    none = write_config(tmp_path / "nocert.json5", tls_config(pki, mtls=True, cert=None))
    stranger = write_config(tmp_path / "stranger.json5",
                            {**tls_config(pki, mtls=True, cert="stranger"),
                             "listen": {"endpoints": []}})
    ok = write_config(tmp_path / "ok.json5", {**tls_config(pki, mtls=True),
                                              "listen": {"endpoints": []}})
    assert pair_local(procs, none, ep, "no-cert", session)["received"] == 0
    assert pair_local(procs, stranger, ep, "stranger", session)["received"] == 0
    assert pair_local(procs, ok, ep, "trusted", session)["received"] >= 1000


def test_user_password_demo_and_wrong_credentials_are_refused(tmp_path: Path,
                                                              procs: Any) -> None:
    users = tmp_path / "users.txt"
    users.write_text("teleop:correct-horse-battery\n")

    def usrpwd(password: str | None, listen: list[str]) -> dict[str, Any]:
        auth = ({"usrpwd": {"user": "teleop", "password": password,
                            "dictionary_file": str(users)}} if password else {})
        return {"listen": {"endpoints": listen}, "transport": {"auth": auth}}

    cfg = write_config(tmp_path / "up.json5", usrpwd("correct-horse-battery",
                                                     ["tcp/127.0.0.1:0"]))
    assert_coupled(demo(tmp_path, cfg, "tcp", "usrpwd"))
    session = f"usrpwd-pair-{os.getpid()}"
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    procs.start("remote", "sites.remote", ["--zenoh-config", cfg, "--listen", ep, "--direct",
                                           "--session", session, "--telemetry-hz", "0"])
    wrong = write_config(tmp_path / "wrong.json5", usrpwd("wrong", []))
    anonymous = write_config(tmp_path / "anon.json5", usrpwd(None, []))
    right = write_config(tmp_path / "right.json5", usrpwd("correct-horse-battery", []))
    assert pair_local(procs, wrong, ep, "wrong", session)["received"] == 0
    assert pair_local(procs, anonymous, ep, "anonymous", session)["received"] == 0
    assert pair_local(procs, right, ep, "right", session)["received"] >= 1000
