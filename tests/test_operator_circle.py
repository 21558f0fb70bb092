"""The example operator's command line: bad flags, session names and key files are one line on
stderr with exit status 2 (its run against real sites is in tests/integration/test_operator.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from teleopnet.operator import circle


@pytest.mark.parametrize(("argv", "msg"), [
    (["--radius-m", "-1"], "argument --radius-m: '-1' must be a finite number > 0"),
    (["--period-s", "nan"], "argument --period-s: 'nan' must be finite"),
    (["--duration", "x"], "argument --duration: 'x' is not a number"),
    (["--session", "a/b"], "session name 'a/b'"),
    (["--key-file", "/nonexistent/k"], "--key-file '/nonexistent/k': no such file"),
    (["--connect", "localhost"], "--connect 'localhost': expected PROTOCOL/HOST:PORT"),
])
def test_bad_input_is_one_line(argv: list[str], msg: str, capsys: pytest.CaptureFixture[str]
                               ) -> None:
    try:
        code = circle.main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    err = capsys.readouterr().err
    assert code == 2 and msg in err and err.count("\n") == 1, err


def test_short_key_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k = tmp_path / "k"
    k.write_text("short\n")
    assert circle.main(["--key-file", str(k)]) == 2
    err = capsys.readouterr().err
    assert "at least 16 are needed" in err and err.count("\n") == 1
