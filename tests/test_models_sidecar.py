"""models.sidecar: docs/design.md section 4 sidecar, defaults and unknown-key rejection."""
import json

import pytest

from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ModelError
from vlrc_eval.models.sidecar import (CLIP_MEAN, IMAGENET_MEAN, Sidecar, parse_sidecar,
                                      read_sidecar)


def test_defaults_by_role(tmp_path):
    m = tmp_path / "m.onnx"
    assert read_sidecar(m) == Sidecar()
    assert read_sidecar(m).mean == CLIP_MEAN and read_sidecar(m).classes == CLASSES
    assert read_sidecar(m, "labeler").mean == IMAGENET_MEAN


def test_full_sidecar_roundtrip(tmp_path):
    data = {"output": "embeddings", "classes": ["a", "b"], "mean": [0.5, 0.5, 0.5],
            "std": [0.2, 0.3, 0.4], "input_size": [224, 448], "logit_scale": 50.0}
    (tmp_path / "m.json").write_text(json.dumps(data))
    s = read_sidecar(tmp_path / "m.onnx")
    assert s.output == "embeddings" and s.classes == ("a", "b") and s.input_size == (224, 448)
    assert s.to_dict() == data
    assert s.preprocessing()["input_size"] == [224, 448]


@pytest.mark.parametrize("data, match", [
    ({"ouptut": "logits"}, "unknown key.*ouptut"),
    ({"note": ["not", "a", "string"]}, '"note" as a string'),
    ({"output": "features"}, '"output" "logits" or "embeddings"'),
    ({"classes": "road"}, '"classes" as a list'),
    ({"classes": ["a", "a"]}, "distinct class names"),
    ({"mean": [0.5, 0.5]}, r'"mean" as three numbers'),
    ({"std": [0.5, 0.0, 0.5]}, '"std" > 0'),
    ({"input_size": [224]}, r'"input_size" as \[H, W\]'),
    ({"input_size": [224, 0]}, r'"input_size" as \[H, W\]'),
    ({"logit_scale": -1}, '"logit_scale" > 0'),
    ([1, 2], "a JSON object"),
])
def test_bad_sidecars(data, match):
    with pytest.raises(ModelError, match=match):
        parse_sidecar(data, "m.json")


def test_invalid_json(tmp_path):
    (tmp_path / "m.json").write_text("{oops")
    with pytest.raises(ModelError, match="m.json: expected a JSON sidecar"):
        read_sidecar(tmp_path / "m.onnx")
