"""scripts/average_actors.py writes a checkpoint whose actor is the mean of the given ones'."""
import importlib.util
from pathlib import Path

import pytest
import torch

from tests.training.test_demonstrations import _toy_model

_spec = importlib.util.spec_from_file_location("average_actors",
                                               Path(__file__).parents[1] / "scripts" / "average_actors.py")
average_actors = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(average_actors)


def test_the_written_actor_is_the_mean_of_the_given_actors_and_the_rest_is_the_first(tmp_path):
    from vltsafe_bench.algos import ReachAvoidDDPG

    model, _ = _toy_model(demo_share=0.25, demo_episodes=1)
    model.save(tmp_path / "a.zip")
    critic = {k: v.clone() for k, v in model.critic.state_dict().items()}
    first = {k: v.clone() for k, v in model.actor.state_dict().items()}
    with torch.no_grad():
        for parameter in model.actor.parameters():
            parameter.add_(1.0)
        for parameter in model.critic.parameters():
            parameter.add_(5.0)
    model.save(tmp_path / "b.zip")
    assert average_actors.main([str(tmp_path / "mean.zip"), str(tmp_path / "a.zip"), str(tmp_path / "b.zip")]) == 0
    mean = ReachAvoidDDPG.load(tmp_path / "mean.zip", device="cpu")
    for name, parameter in mean.actor.named_parameters():
        torch.testing.assert_close(parameter, first[name] + 0.5)
    for name, value in mean.actor_target.state_dict().items():
        torch.testing.assert_close(value, mean.actor.state_dict()[name])
    for name, value in mean.critic.state_dict().items():
        torch.testing.assert_close(value, critic[name])


def test_a_missing_checkpoint_is_refused_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit):
        average_actors.main([str(tmp_path / "out.zip"), str(tmp_path / "round-01.zip")])
    assert f"{tmp_path / 'round-01.zip'} does not exist" in capsys.readouterr().err
