"""Subprocess smoke run of `metacontroller metamorph`, then `metacontroller table1` on one task (tiny)."""

import dataclasses
import gzip
import json
import math
import os
import subprocess
import sys
from pathlib import Path

from support.demos import write_dataset

from metacontroller.model.data.splits import default_splits, write_splits
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.weights.backbone import Backbone


def metacontroller(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    command = [str(Path(sys.executable).with_name("metacontroller")), *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=180, env=env)


def test_metamorph_then_table1_writes_json_and_markdown_and_resumes(tmp_path):
    root = tmp_path / "datasets"
    # Two selection states instead of 10: each selection is a rollout per state (CI time).
    splits = default_splits()
    write_splits(dataclasses.replace(splits, selection_seeds=splits.selection_seeds[:2]), root)
    # 5 demos + 2 to compare open-loop; an expert return for the normalized score to divide by.
    write_dataset(root, "reacher_four-easy", count=7, episode_return=500.0)
    write_dataset(root, "pendulum-swingup", count=3)
    env = {**os.environ, "METACONTROLLER_DATASETS": str(root), "OMP_NUM_THREADS": "1"}

    out = metacontroller("metamorph", "--run-dir", str(tmp_path / "mm"), "--steps", "2", "--batch-size", "2",
                         "--hidden", "32", "--heads", "2", "--blocks", "1", "--warmup", "1", "--threads", "1",
                         "--tasks", "pendulum-swingup", env=env)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]

    results = tmp_path / "results"
    args = ("table1", "--methods", "ours,fsdt,metamorph", "--tasks", "reacher_four-easy",
            "--backbone", "random", "--metamorph", str(tmp_path / "mm" / "model"), "--steps", "2",
            "--select-every", "0", "--eval-episodes", "1", "--results", str(results),
            "--threads", "1")  # fmt: skip
    out = metacontroller(*args, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    table = json.loads((results / "table1-5shot.json").read_text())
    assert list(table["methods"]) == ["fsdt", "metamorph", "ours"] and table["eval_seeds"] == [100_000]
    for row in table["methods"].values():
        cell = row["tasks"]["reacher_four-easy"]
        assert cell["seeds"] == [100_000] and cell["train_seeds"] == [0] and len(cell["runs"]) == 1
        assert len(cell["runs"][0]["returns"]) == 1 and cell["runs"][0]["train"]["steps"] == 2
        assert math.isfinite(cell["normalized_mean"]) and cell["expert"] == 500.0
        assert row["average"] == {"normalized_mean": cell["normalized_mean"], "tasks": 1}
        open_loop = cell["runs"][0]["open_loop"]
        assert open_loop["trajectories"] == [6, 5] and open_loop["steps"] == 2 * 30  # best stage first
        assert cell["open_loop_mse"] == open_loop["mse"] > 0 and cell["open_loop_zero_mse"] > 0
    assert table["paper"]["ours"]["average"] == 71.1
    cell_file = results / "table1-5shot" / "ours" / "reacher_four-easy.json.gz"
    assert "initial_losses" in json.loads(gzip.decompress(cell_file.read_bytes()))["runs"][0]["train"]
    assert "initial_losses" not in table["methods"]["ours"]["tasks"]["reacher_four-easy"]["runs"][0]["train"]
    markdown = (results / "table1-5shot.md").read_text()
    assert "Command: `metacontroller table1 --methods ours,fsdt,metamorph" in markdown
    rows = [line for line in markdown.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| method | hopper hop |") and rows[0].endswith("| avg. |")
    assert [r.split(" | ")[0] for r in rows[1:7]] == ["| FS-DT", "| MetaMorph", "| Ours", "| *paper: FS-DT*",
                                                      "| *paper: MetaMorph*", "| *paper: Ours*"]  # fmt: skip
    assert rows[6].endswith("| 71.1 |") and all(len(r.split(" | ")) == 10 for r in rows[:7])
    open_loop_rows = rows[8:]  # after the open-loop table's header
    labels = ["| FS-DT", "| MetaMorph", "| Ours", "| *zero policy*"]
    assert [r.split(" | ")[0] for r in open_loop_rows] == labels
    assert all(r.count("–") == 7 for r in open_loop_rows)  # one task of 8 was run
    assert (results / "table1-5shot" / "ours" / "reacher_four-easy-0.safetensors").exists()

    # A second run finds every cell cached; other settings would recompute.
    out = metacontroller(*args, env=env)
    assert out.returncode == 0 and out.stderr.count('"cached"') == 3, out.stderr[-3000:]
    # Naming the backbone's own LoRA rank is the default, so ours' cell is the same one.
    ours_only = ["ours" if a == "ours,fsdt,metamorph" else a for a in args]
    rank = str(Backbone.random().config.lora_rank)
    out = metacontroller(*ours_only, "--lora-rank", rank, env=env)
    assert out.returncode == 0 and out.stderr.count('"cached"') == 1, out.stderr[-3000:]
    # The table it writes still shows the other methods' cells cached in the folder.
    table = json.loads((results / "table1-5shot.json").read_text())
    assert list(table["methods"]) == ["fsdt", "metamorph", "ours"]

    # A second training seed trains once more per cell, reuses the first run, and averages both. The cell
    # here is a plain <task>.json, as cells were cached before they were gzipped: it still counts, and
    # adding the run moves it to <task>.json.gz.
    cell_file = results / "table1-5shot" / "fsdt" / "reacher_four-easy.json.gz"
    cell_file.with_suffix("").write_bytes(gzip.decompress(cell_file.read_bytes()))
    cell_file.unlink()
    fsdt_only = ["fsdt" if a == "ours,fsdt,metamorph" else a for a in args]
    out = metacontroller(*fsdt_only, "--train-seeds", "2", env=env)
    assert out.returncode == 0 and out.stderr.count('"cached"') == 1, out.stderr[-3000:]
    assert cell_file.exists() and not cell_file.with_suffix("").exists()
    table = json.loads((results / "table1-5shot.json").read_text())
    cell = table["methods"]["fsdt"]["tasks"]["reacher_four-easy"]
    means = [run["normalized_mean"] for run in cell["runs"]]
    assert cell["train_seeds"] == [0, 1] and math.isclose(cell["normalized_mean"], sum(means) / 2)
    assert "2 training run(s) per cell, ± over the runs" in (results / "table1-5shot.md").read_text()

    # From the cache alone: only FS-DT has both seeds' runs; the other two methods are left out, untrained.
    out = metacontroller(*args, "--train-seeds", "2", "--cached-only", env=env)
    assert out.returncode == 0 and out.stderr.count('"left_out"') == 2, out.stderr[-3000:]
    assert '"loss"' not in out.stderr
    assert list(json.loads((results / "table1-5shot.json").read_text())["methods"]) == ["fsdt"]

    # Several state-noise levels: each level's runs are cached on their own, and each seed keeps the level
    # with the best selection score; adding a level trains only that level.
    swept = results / "swept"
    swept_args = ("table1", "--methods", "ours,fsdt", "--tasks", "reacher_four-easy", "--backbone", "random",
                  "--steps", "2", "--select-every", "2", "--eval-episodes", "1", "--results", str(swept),
                  "--threads", "1", "--state-noise", "0", "0.1")  # fmt: skip
    out = metacontroller(*swept_args, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    out = metacontroller(*swept_args, "0.2", env=env)
    assert out.returncode == 0 and out.stderr.count('"cached"') == 4, out.stderr[-3000:]
    table = json.loads((swept / "table1-5shot.json").read_text())
    levels = {}
    for method, row in table["methods"].items():
        cell = row["tasks"]["reacher_four-easy"]
        assert cell["settings"]["state_noise"] == [0.0, 0.1, 0.2]
        train = cell["runs"][0]["train"]
        scores = train["state_noise_selection"]
        assert set(scores) == {"0.0", "0.1", "0.2"} and train["selection_score"] == max(scores.values())
        levels[method] = swept / "table1-5shot" / method / f"state-noise-{train['state_noise']}"
        assert scores[str(train["state_noise"])] == train["selection_score"]
        cached = json.loads(gzip.decompress((levels[method] / "reacher_four-easy.json.gz").read_bytes()))
        assert cached["runs"][0]["normalized_mean"] == cell["normalized_mean"]
    kept = swept / "table1-5shot" / "ours" / "reacher_four-easy-0.safetensors"
    assert kept.read_bytes() == (levels["ours"] / kept.name).read_bytes()

    # Several matching temperatures and action gains: the selection states choose one of each for ours'
    # kept snapshot, and the adapter the cell keeps is served at them.
    tempered = results / "tempered"
    out = metacontroller("table1", "--methods", "ours", "--tasks", "reacher_four-easy", "--backbone",
                         "random", "--steps", "2", "--select-every", "2", "--eval-episodes", "1", "--results",
                         str(tempered), "--threads", "1", "--temperatures", "1", "2",
                         "--action-gains", "1", "3", env=env)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    table = json.loads((tempered / "table1-5shot.json").read_text())
    cell = table["methods"]["ours"]["tasks"]["reacher_four-easy"]
    train = cell["runs"][0]["train"]
    assert cell["settings"]["temperatures"] == [1.0, 2.0]
    assert set(train["temperature_scores"]) == {"1.0", "2.0"}
    adapter = Adapter.load(tempered / "table1-5shot" / "ours" / "reacher_four-easy-0.safetensors")
    best = max(train["temperature_scores"], key=train["temperature_scores"].__getitem__)
    assert adapter.matching_temperature == float(best)
    assert cell["settings"]["action_gains"] == [1.0, 3.0]
    gains = train["action_gain_scores"]
    assert set(gains) == {"1.0", "3.0"} and adapter.action_gain == float(max(gains, key=gains.__getitem__))
