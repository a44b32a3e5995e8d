"""Audit the table's checkpoint selection: one few-shot run (a method, task and seed at the table's
settings) whose every snapshot is also scored on more selection-like states and on the evaluation states,
which choose nothing. Writes OUTPUT/<method>-<task>-<seed>.jsonl and the summary OUTPUT/audit.md."""

import json

from metacontroller.model.eval.selection_audit import AuditConfig

Args = AuditConfig


def run(args: AuditConfig) -> int:
    from metacontroller.model.eval.selection_audit import run_audit

    path = run_audit(args)
    print(json.dumps({"rows": str(path), "summary": str(args.output / "audit.md")}))
    return 0
