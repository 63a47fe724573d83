"""scripts/check_scenes.py refuses what it cannot use before it builds anything."""
import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("check_scenes",
                                               Path(__file__).parents[1] / "scripts" / "check_scenes.py")
check_scenes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check_scenes)


def test_a_missing_checkpoint_is_refused_naming_it(tmp_path, capsys):
    missing = tmp_path / "best.zip"
    with pytest.raises(SystemExit):
        check_scenes.main([str(missing)])
    assert f"{missing} does not exist" in capsys.readouterr().err


def test_negative_noise_is_refused_naming_the_value(tmp_path, capsys):
    checkpoint = tmp_path / "best.zip"
    checkpoint.write_bytes(b"")
    with pytest.raises(SystemExit):
        check_scenes.main([str(checkpoint), "--noise", "-0.1"])
    assert "--noise must be >= 0, got -0.1" in capsys.readouterr().err
