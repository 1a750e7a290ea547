"""CLI contract: help with examples, no heavy imports for --help, one-line errors with documented exit codes."""

import subprocess
import sys

import pytest

from omnitrack.cli import main

STAGES = ["synth", "calibrate", "extract-features", "train-svm", "detect", "track", "evaluate"]


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("stage", STAGES)
def test_stage_help_shows_an_example(stage, capsys):
    code, out, err = run([stage, "--help"], capsys)
    assert code == 0
    assert "Example" in out and "omnitrack" in out and stage in out


def test_top_help_lists_every_stage(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0
    for s in STAGES:
        assert s in out
    assert "Exit codes" in out


def test_help_does_not_import_heavy_modules():
    code = ("import sys\nfrom omnitrack.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "for s in STAGES:\n    main([s, '--help'])\n"
            "bad = [m for m in ('numba', 'cv2', 'scipy', 'sklearn', 'matplotlib') if m in sys.modules]\n"
            "print('HEAVY', bad)\n")
    code = code.replace("STAGES", repr(STAGES))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "HEAVY []" in res.stdout, res.stdout[-500:] + res.stderr[-500:]


def test_config_typo_exit_2_with_hint(tmp_path, capsys):
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "config.yaml").write_text("evaluate:\n  iou_treshold: 0.5\n")
    code, out, err = run(["-w", str(ws), "evaluate", str(tmp_path)], capsys)
    assert code == 2
    assert "did you mean 'iou_threshold'" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_wrong_type_exit_2(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("evaluate:\n  iou_threshold: high\n")
    code, _, err = run(["-w", str(tmp_path / "ws"), "--config", str(cfg), "evaluate", str(tmp_path)], capsys)
    assert code == 2 and "expected float, got 'high'" in err


def test_missing_config_file_exit_2(tmp_path, capsys):
    code, _, err = run(["-w", str(tmp_path), "--config", str(tmp_path / "nope.yaml"), "evaluate", str(tmp_path)],
                       capsys)
    assert code == 2 and "nope.yaml not found" in err


@pytest.mark.parametrize("argv", [
    ["evaluate", "/no/such/gt"],
    ["track", "/no/such/input"],
    ["synth", "OUT", "--camera", "/no/such/camera.yaml"],
])
def test_missing_input_is_one_line(tmp_path, capsys, argv):
    code, out, err = run(["-w", str(tmp_path / "ws")] + argv, capsys)
    assert code in (1, 2)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "/no/such" in err


def test_click_usage_errors_are_one_line(capsys):
    code, _, err = run(["detect", "--bogus"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--bogus" in err
    code, _, err = run(["nosuchstage"], capsys)
    assert code == 2 and "No such command" in err


def test_bad_pattern_is_usage_error(tmp_path, capsys):
    (tmp_path / "imgs").mkdir()
    code, _, err = run(["-w", str(tmp_path / "ws"), "calibrate", str(tmp_path / "imgs"), "--pattern", "nine"],
                       capsys)
    assert code == 2 and "COLSxROWS" in err
