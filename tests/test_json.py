"""The strict-JSON writer (ehsjax/_core/_json.py): non-finite values written as null and
counted, one file writer."""

import math

import numpy as np
from helpers import strict_loads

from ehsjax._core._json import strict_json


def test_json_is_strict_for_failed_runs():
    clean, n = strict_json({"a": [1.0, math.inf, np.float64(np.nan)], "b": np.array([np.inf])})
    assert clean == {"a": [1.0, None, None], "b": [None]} and n == 3


def test_result_records_count_their_non_finite_values(tmp_path):
    # A result's to_dict() counts the values it wrote as null; the file writer adds no second note.
    from ehsjax._core._json import json_text, write_json

    clean, n = strict_json({"metrics": {"max_abs_u": np.inf}, "notes": []})
    assert clean == {"metrics": {"max_abs_u": None}, "notes": []} and n == 1
    text = write_json(tmp_path / "r.json", clean)
    assert (tmp_path / "r.json").read_text() == text == json_text(clean)
    assert strict_loads(text)["notes"] == []
