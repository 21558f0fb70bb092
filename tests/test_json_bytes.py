"""The JSON the telemetry and the recordings' JSON channels carry (``json_bytes``): standard JSON
(no ``NaN``/``Infinity`` tokens), non-finite floats as ``null``, strings exactly as given."""

from __future__ import annotations

import json
import math

import numpy as np

from teleopnet.recording.writer import json_bytes


def _strict(data: bytes) -> object:
    def refuse(token: str) -> None:
        raise AssertionError(f"non-standard JSON token {token}")

    return json.loads(data, parse_constant=refuse)


def test_strings_keep_every_letter_and_nonfinite_floats_are_null() -> None:
    msg = {"state": "maintenance", "note": "info: infinite nan", "tdot": math.nan,
           "delay_max_s": -math.inf, "q": np.array([0.5, np.inf]), "k": np.float64(math.nan),
           "rows": [(1.0, math.inf)], "n": 3}
    got = _strict(json_bytes(msg))
    assert got == {"state": "maintenance", "note": "info: infinite nan", "tdot": None,
                   "delay_max_s": None, "q": [0.5, None], "k": None, "rows": [[1.0, None]],
                   "n": 3}


def test_other_objects_are_their_str() -> None:
    class Where:
        def __str__(self) -> str:
            return "here"

    assert _strict(json_bytes({"at": Where()})) == {"at": "here"}
