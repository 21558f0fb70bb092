"""``teleop view``: bad input is one line and exit status 2, before anything is served."""

from __future__ import annotations

from pathlib import Path

import pytest

from teleopnet.cli import main


@pytest.mark.parametrize(("args", "needle"), [
    (["--setpoint-hz", "500"], "--setpoint-hz 500: give a rate between 30 and 100"),
    (["--hz", "5"], "--hz 5: give a view rate between 30 and 240"),
    (["--scenario", "no-such-scenario"], "no-such-scenario"),
    (["--session", "bad name!"], "bad name!"),
    (["missing.mcap"], "no such recording"),
])
def test_bad_input_is_one_line(args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
                               ) -> None:
    assert main(["view", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_a_file_that_is_not_a_recording_is_one_line(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "notes.mcap"
    f.write_text("not an mcap file")
    assert main(["view", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not an MCAP recording" in err, err
