"""Model directories: atomic, versioned by content, and loaded without executing code."""

import json

import numpy as np
import pytest

from netrobot.learning.model_store import ModelError, load_model, save_model


def test_round_trip_and_content_version(tmp_path):
    data = tmp_path / "train.csv"
    data.write_text("TRIAL\n1\n")
    arrays = {"w": np.arange(6.0).reshape(2, 3), "names": np.array(["a", "b"])}
    first = save_model(tmp_path / "m", name="m", config={"k": 3}, arrays=arrays, inputs=[data],
                       metrics={"accuracy": 0.5})
    loaded = load_model(tmp_path / "m")
    assert loaded.config == {"k": 3}
    assert np.array_equal(loaded.arrays["w"], arrays["w"])
    assert list(loaded.arrays["names"]) == ["a", "b"]
    assert loaded.manifest["inputs"][0]["sha256"] == first.manifest["inputs"][0]["sha256"]
    assert loaded.version == first.version
    again = save_model(tmp_path / "m", name="m", config={"k": 3}, arrays=arrays)
    assert again.version == first.version  # same content, same version
    other = save_model(tmp_path / "m", name="m", config={"k": 4}, arrays=arrays)
    assert other.version != first.version
    assert load_model(tmp_path / "m").config == {"k": 4}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "train.csv"]  # no leftovers


def test_object_arrays_are_refused_not_unpickled(tmp_path):
    save_model(tmp_path / "m", name="m", config={}, arrays={"x": np.zeros(2)})
    evil = {"x": np.array([object()], dtype=object)}
    np.savez(tmp_path / "m" / "arrays.npz", **evil)  # needs pickle to load
    with pytest.raises(ModelError, match=r"arrays\.npz: not a readable array file"):
        load_model(tmp_path / "m")


def test_missing_or_foreign_directories_are_clear_errors(tmp_path):
    with pytest.raises(ModelError, match="not a netrobot model"):
        load_model(tmp_path / "nothing")
    save_model(tmp_path / "m", name="m", config={}, arrays={})
    manifest = json.loads((tmp_path / "m" / "manifest.json").read_text())
    manifest["format"] = "other/9"
    (tmp_path / "m" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="format"):
        load_model(tmp_path / "m")
