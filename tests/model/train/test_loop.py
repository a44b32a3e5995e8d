import pytest
from torch import nn

from metacontroller.model.errors import InvalidInputError
from metacontroller.model.train.loop import FitConfig, fit


class _NoBatch:
    def to(self, device):
        return self


def _run(config: FitConfig, select: bool = True) -> tuple[list[float], dict, float]:
    """Fit one weight from 0 toward 1; return the raw weight before every step, the metrics and the kept
    weight. Selection scores the weight itself."""
    model = nn.Linear(1, 1, bias=False)
    nn.init.zeros_(model.weight)
    raw: list[float] = []

    def sample(rng):
        raw.append(model.weight.item())
        return _NoBatch()

    metrics = fit(model, model.parameters(), sample, lambda batch: ((model.weight - 1.0) ** 2).sum(), config,
                  select=(lambda: model.weight.item()) if select else None)  # fmt: skip
    return raw, metrics, model.weight.item()


def test_moving_average_is_what_selection_scores_and_the_run_keeps():
    plain = FitConfig(steps=6, batch_size=1, learning_rate=0.1, select_every=1)
    averaged = FitConfig(steps=6, batch_size=1, learning_rate=0.1, select_every=1, ema=0.9)
    raw_plain, _, _ = _run(plain)
    raw, metrics, kept = _run(averaged)
    assert raw == raw_plain  # scoring the average leaves the optimization alone
    expected, average = [], raw[0]
    for step in range(1, 6):
        decay = averaged.ema_decay(step)
        average = decay * average + (1 - decay) * raw[step]
        expected.append(average)
    scores = [score for _, score in metrics["curve"]]
    assert scores[:5] == pytest.approx(expected, rel=1e-6)
    assert all(score < weight for score, weight in zip(scores, raw[1:], strict=False))  # it lags
    assert kept == scores[-1] and metrics["selected_step"] == 6
    _, _, unselected = _run(averaged, select=False)
    assert unselected == kept  # without selection the run also ends on the average


def test_moving_average_decay_is_checked():
    with pytest.raises(InvalidInputError, match="ema"):
        FitConfig(ema=1.0)
    with pytest.raises(InvalidInputError, match="ema"):
        FitConfig(ema=-0.1)
