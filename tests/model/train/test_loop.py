import pytest
from torch import nn

from metacontroller.model.errors import InvalidInputError
from metacontroller.model.train.loop import FitConfig, fit


class _NoBatch:
    def to(self, device):
        return self


def _run(config: FitConfig, select: bool = True, on_event=None) -> tuple[list[float], dict, float]:
    """Fit one weight from 0 toward 1; return the raw weight before every step, the metrics and the kept
    weight. Selection scores the weight itself."""
    model = nn.Linear(1, 1, bias=False)
    nn.init.zeros_(model.weight)
    raw: list[float] = []

    def sample(rng):
        raw.append(model.weight.item())
        return _NoBatch()

    metrics = fit(model, model.parameters(), sample, lambda batch: ((model.weight - 1.0) ** 2).sum(), config,
                  select=(lambda: model.weight.item()) if select else None, on_event=on_event)  # fmt: skip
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


def test_anchor_pulls_the_trained_weight_toward_its_start_and_reports_the_loss_alone():
    # Minimizing (w - 1)^2 + a * w^2 from w = 0 ends at w = 1 / (1 + a).
    events: list[dict] = []
    config = FitConfig(steps=400, batch_size=1, learning_rate=0.01, anchor=1.0, event_every=10)
    _, _, anchored = _run(config, select=False, on_event=events.append)
    assert anchored == pytest.approx(0.5, abs=0.03)
    assert events[-1]["loss"] == pytest.approx(0.25, abs=0.03)  # without the penalty (0.25 more)
    _, _, free = _run(FitConfig(steps=400, batch_size=1, learning_rate=0.01), select=False)
    assert free == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize("strength", [-0.1, float("inf"), float("nan")])
def test_anchor_strength_is_checked(strength):
    with pytest.raises(InvalidInputError, match="anchor"):
        FitConfig(anchor=strength)
