"""scripts/clone_offline.py refuses what it cannot use before it builds anything."""
import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("clone_offline",
                                               Path(__file__).parents[2] / "scripts" / "clone_offline.py")
clone_offline = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(clone_offline)


def test_a_run_without_its_replay_buffer_is_refused_naming_the_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit):
        clone_offline.main([str(tmp_path)])
    assert f"{tmp_path / 'checkpoint' / 'replay_buffer.pkl'} does not exist" in capsys.readouterr().err


def test_an_unknown_variant_is_refused_naming_the_choices(tmp_path, capsys):
    with pytest.raises(SystemExit):
        clone_offline.main([str(tmp_path), "--variants", "plain", "wide"])
    err = capsys.readouterr().err
    assert "['wide']" in err and "'box_relative'" in err


def test_transformer_overrides_read_python_literals_and_bare_words():
    assert clone_offline.transformer_overrides(["head_hidden=(256, 256)", "readout=stack", "n_layer=3"]) == {
        "head_hidden": (256, 256), "readout": "stack", "n_layer": 3}
    with pytest.raises(ValueError, match="not FIELD=VALUE"):
        clone_offline.transformer_overrides(["readout"])


@pytest.mark.parametrize("setting, named", [("bogus=1", "bogus"), ("readout=pooled", "'pooled'")])
def test_a_bad_transformer_setting_is_refused_before_the_run_is_read(tmp_path, capsys, setting, named):
    with pytest.raises(SystemExit):
        clone_offline.main([str(tmp_path), "--set", setting])
    err = capsys.readouterr().err
    assert named in err and "readout" in err  # the bad value and the fields one may set
    assert "does not exist" not in err
