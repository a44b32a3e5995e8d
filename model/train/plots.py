"""Learning-curve figures: the meta-training loss (from a run's `metrics.csv`) and a fine-tuning run's
selection score against steps (from an adapter's metadata). matplotlib is the optional `plot` extra."""

import csv
from collections.abc import Sequence
from pathlib import Path

from metacontroller.model.atomic import write_atomically


def _pyplot():  # noqa: ANN202  (matplotlib.pyplot, imported lazily: the server never plots)
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only: no display on a server or in CI
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError("plotting needs matplotlib: pip install 'meta-controller[plot]'") from e
    return plt


def _save(figure, path: Path) -> Path:  # noqa: ANN001
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, lambda tmp: figure.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=120))
    return path


def plot_loss(metrics_csv: Path, output: Path) -> Path:
    """Meta-training loss (and learning rate) against step, from `metrics.csv`, into `output` (PNG)."""
    with metrics_csv.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{metrics_csv} has no logged steps yet")
    steps = [int(r["step"]) for r in rows]
    plt = _pyplot()
    figure, loss_axis = plt.subplots(figsize=(6, 3.5))
    loss_axis.plot(steps, [float(r["loss"]) for r in rows], color="tab:blue")
    loss_axis.set(xlabel="step", ylabel="training loss", yscale="log",
                  title=f"meta-training: {metrics_csv.parent.name}")  # fmt: skip
    rate_axis = loss_axis.twinx()
    rate_axis.plot(steps, [float(r["lr"]) for r in rows], color="tab:gray", linewidth=0.8)
    rate_axis.set_ylabel("learning rate", color="tab:gray")
    figure.tight_layout()
    try:
        return _save(figure, output)
    finally:
        plt.close(figure)


def plot_selection_curve(curve: Sequence[tuple[int, float]], output: Path, title: str) -> Path:
    """A fine-tuning run's selection score (mean return on the selection states) against step."""
    if not curve:
        raise ValueError("the run recorded no selection scores (fine-tune with select_every > 0)")
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(5, 3.5))
    steps, scores = zip(*curve, strict=True)
    axis.plot(steps, scores, marker="o")
    best = max(range(len(scores)), key=scores.__getitem__)
    axis.scatter([steps[best]], [scores[best]], color="tab:red", zorder=3, label="selected")
    axis.set(xlabel="fine-tuning step", ylabel="selection return", title=title)
    axis.legend()
    figure.tight_layout()
    try:
        return _save(figure, output)
    finally:
        plt.close(figure)
