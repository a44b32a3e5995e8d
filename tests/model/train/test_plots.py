"""Learning-curve figures are real PNG files, and empty inputs say what is missing."""

import pytest

from metacontroller.model.train.plots import plot_loss, plot_selection_curve

PNG = b"\x89PNG\r\n\x1a\n"


def test_loss_plot_from_metrics_csv(tmp_path):
    metrics = tmp_path / "metrics.csv"
    metrics.write_text("step,loss,lr,episodes_per_s,seconds\n50,0.4,2e-4,9.8,81\n100,0.13,4e-4,8.4,95\n")
    path = plot_loss(metrics, tmp_path / "plots" / "loss.png")
    assert path.read_bytes().startswith(PNG)
    metrics.write_text("step,loss,lr,episodes_per_s,seconds\n")
    with pytest.raises(ValueError, match="no logged steps"):
        plot_loss(metrics, tmp_path / "empty.png")


def test_selection_curve_plot(tmp_path):
    path = plot_selection_curve([(100, 310.0), (200, 455.5), (300, 420.0)], tmp_path / "curve.png", "t")
    assert path.read_bytes().startswith(PNG)
    with pytest.raises(ValueError, match="select_every"):
        plot_selection_curve([], tmp_path / "none.png", "t")
