"""tests/phases.py sums the workers' JAX phases: by hand on two workers' files."""

import json

import pytest

from tests import phases


def test_the_phases_of_two_workers_add_up(tmp_path):
    (tmp_path / "gw0.json").write_text(json.dumps({"tests": {"a": {"total": 10.0, "trace": 2.0, "lower": 1.0, "compile": 3.0, "cache_load": 2.5}},
                                                   "traced": {"step": {"seconds": 2.0, "traces": 1}}}))
    (tmp_path / "gw1.json").write_text(json.dumps({"tests": {"b": {"total": 6.0, "trace": 4.0}, "c": {"total": 4.0}},
                                                   "traced": {"step": {"seconds": 3.0, "traces": 2}, "reset": {"seconds": 1.0, "traces": 1}}}))
    text = phases.summarize(tmp_path)
    assert text.splitlines()[0] == "3 tests, 20 s in all (summed over the workers)"
    assert "trace                            6.0 s  30.0 %" in text and "lower                            1.0 s   5.0 %" in text
    assert "the rest (running, Python)      10.0 s  50.0 %" in text and "loading from the cache: 2.5 s" in text
    assert text.index("step                             5.0 s in 3 traces") < text.index("reset                            1.0 s in 1 traces")
    with pytest.raises(SystemExit, match="no phases in"):
        phases.summarize(tmp_path / "none")
