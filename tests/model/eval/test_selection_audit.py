"""The selection audit: it scores what the protocol scores, plus more states, and summarizes the choices."""

import dataclasses
import json

import pytest
from support.demos import write_dataset

from metacontroller.model.data.splits import default_splits, write_splits
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.eval.selection_audit import AuditConfig, run_audit, summarize
from metacontroller.model.eval.table import Sources, TableConfig, train_run

TASK = "reacher_four-easy"


def test_the_audit_leaves_the_run_and_its_selection_scores_as_the_protocol_has_them(tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    splits = default_splits()  # 2 selection and 2 evaluation states (CI time)
    write_splits(dataclasses.replace(splits, selection_seeds=splits.selection_seeds[:2],
                                     eval_seeds=splits.eval_seeds[:2]), root)  # fmt: skip
    write_dataset(root, TASK, count=5, episode_return=500.0)
    monkeypatch.setenv("METACONTROLLER_DATASETS", str(root))
    table = TableConfig(methods="fsdt", steps=2, select_every=1)
    _, protocol = train_run("fsdt", TASK, table, Sources(table), tmp_path)

    audit = AuditConfig(method="fsdt", task=TASK, steps=2, select_every=1, more_states=1,
                        output=tmp_path / "a")  # fmt: skip
    rows = [json.loads(line) for line in run_audit(audit).read_text().splitlines()]
    assert [r["snapshot"] for r in rows] == [1, 2]
    assert [r["selection"] for r in rows] == [score for _, score in protocol["curve"]]
    assert "| fsdt | reacher_four-easy | 1 |" in (tmp_path / "a" / "audit.md").read_text()


def test_the_summary_reads_each_choice_off_the_evaluation_column(tmp_path):
    def write(name: str, rows: list[tuple[float, float, float]]) -> None:
        lines = [json.dumps({"snapshot": i, "selection": a, "selection_more": b, "evaluation_return": 0.0,
                             "evaluation_normalized": c}) for i, (a, b, c) in enumerate(rows)]  # fmt: skip
        (tmp_path / f"{name}.jsonl").write_text("\n".join(lines) + "\n")

    # The 10 states pick snapshot 0 (eval 10), all states snapshot 1 (eval 30), the best is 2 (eval 50).
    write("ours-hopper-hop-0", [(9, 1, 10), (5, 8, 30), (1, 2, 50)])
    write("ours-hopper-hop-1", [(1, 9, 20), (5, 1, 40), (3, 3, 0)])  # 40, 20, 40; mean 20, last 0
    row = next(line for line in summarize(tmp_path).splitlines() if line.startswith("| ours | hopper-hop"))
    assert row == "| ours | hopper-hop | 2 | 25.0 | 25.0 | 45.0 | 25.0 | 25.0 | -0.25 | 0.00 |"


def test_bad_settings_are_refused_by_name():
    with pytest.raises(InvalidInputError, match="method 'dagger'"):
        AuditConfig(method="dagger")
    with pytest.raises(InvalidInputError, match="unknown task 'hopper-fly'"):
        AuditConfig(task="hopper-fly")
