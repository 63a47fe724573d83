"""scripts/refit_choice.py: the choice's targets and weights, where the scores sit in the head, the fit."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

_spec = importlib.util.spec_from_file_location("refit_choice",
                                               Path(__file__).parents[1] / "scripts" / "refit_choice.py")
refit_choice = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(refit_choice)


def test_the_target_is_the_nearest_candidate_and_agreeing_candidates_weigh_nothing():
    candidates = np.array([[[0.0, 1.0], [0.0, -1.0]],    # the label is at candidate 1
                           [[0.5, 0.5], [0.5, 0.5]]])   # the candidates agree
    labels = np.array([[0.0, -0.9], [0.0, 0.0]])
    targets, weights = refit_choice.choice_targets(candidates, labels)
    assert targets.tolist()[0] == 1
    assert weights[0] == pytest.approx(1.9 ** 2 - 0.1 ** 2)
    assert weights[1] == 0.0


@pytest.mark.parametrize("horizon, expected", [(1, [3, 7]), (2, [6, 13])])
def test_the_score_rows_are_the_last_of_each_candidates_block(horizon, expected):
    from vltsafe_bench.policies.modes import ModeHead

    head = ModeHead(features_dim=5, action_dim=3, hidden=[4], modes=2, activation=torch.nn.ReLU, horizon=horizon)
    rows = head.score_rows()
    assert rows == expected
    features = torch.randn(6, 5)
    with torch.no_grad():
        head.net[-1].bias[rows] += 10.0  # moving only those rows moves only the scores
        chunks, scores = head.chunks(features)
        head.net[-1].bias[rows] -= 10.0
        chunks_back, scores_back = head.chunks(features)
    assert torch.equal(chunks, chunks_back)
    assert torch.allclose(scores - scores_back, torch.full_like(scores, 10.0))


def test_the_fit_learns_a_separable_choice_and_ignores_states_of_no_weight():
    rng = np.random.default_rng(0)
    hidden = rng.normal(size=(400, 3)).astype(np.float32)
    targets = (hidden[:, 0] > 0).astype(np.int64)
    weights = np.ones(400)
    weights[:100] = 0.0
    targets[:100] = 1 - targets[:100]  # wrong targets on the states that weigh nothing
    weight, bias = refit_choice.fit_scores(hidden, targets, weights, torch.zeros(2, 3), torch.zeros(2))
    chosen = (torch.as_tensor(hidden) @ weight.T + bias).argmax(dim=1).numpy()
    assert (chosen[100:] == targets[100:]).mean() > 0.97
    assert (chosen[:100] != targets[:100]).mean() > 0.97


def test_a_missing_checkpoint_and_an_existing_output_are_refused_before_anything_runs(tmp_path, capsys):
    with pytest.raises(SystemExit):
        refit_choice.main([str(tmp_path / "none.zip"), "--out", str(tmp_path / "out.zip")])
    assert "none.zip does not exist" in capsys.readouterr().err
    checkpoint, config, out = tmp_path / "best.zip", tmp_path / "config.json", tmp_path / "out.zip"
    for path in (checkpoint, config, out):
        path.write_text("{}")
    with pytest.raises(SystemExit):
        refit_choice.main([str(checkpoint), "--out", str(out)])
    assert "out.zip exists" in capsys.readouterr().err
    assert out.read_text() == "{}"
