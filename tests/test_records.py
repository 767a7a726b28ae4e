"""Result files: strict JSON that parses back to the same values, flat lists on one line."""

import json
import math

import numpy as np

from irm_nav import records


def test_a_written_file_parses_back_to_its_values_with_undefined_figures_as_null(tmp_path):
    data = {"seeds": np.arange(3), "per_seed": [{"sr": 0.5, "curve": [1.0, math.nan]}, {"sr": np.float32(0.25)}],
            "episodes": {"outcome": [[1, 3], [2]]}, "empty": {}, "none": [], "name": "td3", "inf": math.inf}
    path = records.write_json(tmp_path / "cell.json", data)
    assert json.loads(path.read_text()) == {
        "seeds": [0, 1, 2], "per_seed": [{"sr": 0.5, "curve": [1.0, None]}, {"sr": 0.25}],
        "episodes": {"outcome": [[1, 3], [2]]}, "empty": {}, "none": [], "name": "td3", "inf": None}
    lines = path.read_text().splitlines()
    assert ' "seeds": [0,1,2],' in lines and "   [1,3]," in lines  # a list of numbers takes one line
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temporary file renamed over the target
