"""Config: strict validation, did-you-mean hints, YAML merge, and the generated default.yaml does not drift."""

from pathlib import Path

import pytest

from omnitrack import config
from omnitrack.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


def test_defaults_have_every_section():
    cfg = config.defaults()
    for name in config.section_classes():
        assert cfg[name] is getattr(cfg, name)
    assert cfg.detect.method == "ram-hog"


def test_default_yaml_does_not_drift():
    generated = config.default_yaml()
    on_disk = (REPO / "configs" / "default.yaml").read_text()
    assert on_disk == generated, "configs/default.yaml is stale: run `make config`"


def test_default_yaml_round_trips_to_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(config.default_yaml())
    assert config.load(p) == config.defaults()


def test_every_field_has_a_comment():
    for name, cls in config.section_classes().items():
        comments = config._field_comments(cls)
        import dataclasses

        for f in dataclasses.fields(cls):
            assert comments.get(f.name), f"{name}.{f.name} has no comment"


def test_override_merges(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("detect:\n  threshold: 0.7\n  scale_steps: 2\n")
    cfg = config.load(p)
    assert cfg.detect.threshold == 0.7 and cfg.detect.scale_steps == 2
    assert cfg.detect.nms_iou == config.defaults().detect.nms_iou


def test_int_accepted_for_float_and_list_for_tuple():
    cfg = config.from_mapping({"detect": {"threshold": 1}, "train_svm": {"c_grid": [0.1, 1]}})
    assert cfg.detect.threshold == 1.0 and isinstance(cfg.detect.threshold, float)
    assert cfg.train_svm.c_grid == (0.1, 1.0)


@pytest.mark.parametrize("data, needle", [
    ({"detect": {"treshold": 0.5}}, "did you mean 'threshold'"),
    ({"detec": {"threshold": 0.5}}, "did you mean 'detect'"),
    ({"detect": {"threshold": "high"}}, "detect.threshold': expected float, got 'high'"),
    ({"detect": {"scale_steps": 1.5}}, "detect.scale_steps': expected int"),
    ({"detect": {"threshold": True}}, "expected float"),
    ({"detect": {"method": "yolo"}}, "'yolo' is not one of"),
    ({"detect": "fast"}, "section 'detect' must be a mapping"),
])
def test_errors_name_key_value_and_hint(data, needle):
    with pytest.raises(ConfigError) as ei:
        config.from_mapping(data)
    assert needle in str(ei.value)


def test_bad_yaml_syntax_is_config_error(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("detect: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load(p)


def test_replace_validates():
    cfg = config.defaults()
    assert cfg.replace("detect", threshold=0.9).detect.threshold == 0.9
    with pytest.raises(ConfigError):
        cfg.replace("detect", threshold=2.0)


def test_digest_changes_with_section_only():
    a = config.defaults()
    b = a.replace("detect", threshold=0.9)
    assert a.digest("detect") != b.digest("detect")
    assert a.digest("track") == b.digest("track")
