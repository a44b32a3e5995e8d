"""Micro-batching of control steps: concurrent acts on sessions of one adapter run as one batched step.

A step reads all of the adapter's demo keys and values (sigma) and runs a few hundred small ops; stepping
K sessions together reads them once and runs each op once (`step_many`), ~1.7x less CPU per session step
at K=16. Each adapter gets one `StepBatcher` with `workers` worker threads (one per core that serving
may use), started as steps arrive and ended after `IDLE_SECONDS` without one, so an evicted or deleted
adapter leaves no thread behind. With two workers, 16 sessions run as two batches of 8 on two cores.

Collecting: a worker takes the first waiting step, then waits up to `window` seconds for its share of the
adapter's active sessions (those that stepped in the last `ACTIVE_SECONDS`, divided among the workers) and
steps whatever has come.
Steps that arrive while a batch runs form the next batch, so under load batches grow without waiting.
Callers validate and tokenize their frame before submitting (a bad frame fails only its own call) and
hold their session's lock until their result is back, so a session is never in two batches at once.
"""

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from metacontroller.model.policy import use_serving_threads

StepFn = Callable[[Sequence[Any], torch.Tensor], torch.Tensor]
"""(policies, states (K, J, 3)) -> per-token actions (K, J): `metacontroller.model.policy.step_together`."""
OnBatch = Callable[[int, float], None]
"""Called after each batched step with its number of sessions and the worker's CPU seconds for it."""

ACTIVE_SECONDS = 1.0
"""A session that stepped this recently is waited for (up to the window): it is likely to step again."""
IDLE_SECONDS = 5.0
"""A worker with nothing to do for this long ends; the next step starts a new one."""


@dataclass(eq=False)
class _Request:
    policy: Any
    state: torch.Tensor
    done: threading.Event = field(default_factory=threading.Event)
    tokens: torch.Tensor | None = None
    error: BaseException | None = None


class StepBatcher:
    """Steps the sessions of one adapter together on `workers` threads; `step` blocks until done."""

    def __init__(self, step_fn: StepFn, window_seconds: float, max_batch: int, name: str = "",
                 on_batch: OnBatch | None = None, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.step_fn = step_fn
        self.on_batch = on_batch
        self.window = window_seconds
        self.max_batch = max_batch
        self.name = name
        self.workers = workers
        self._pending: list[_Request] = []
        self._last_step: dict[Any, float] = {}  # policy -> when it last submitted
        self._cond = threading.Condition()
        self._running = 0  # worker threads alive

    def step(self, policy: Any, state: torch.Tensor) -> torch.Tensor:
        """`policy`'s step on `state` (J, 3) -> its per-token actions (J,), batched with concurrent steps."""
        request = _Request(policy, state)
        with self._cond:
            self._pending.append(request)
            self._last_step[policy] = time.monotonic()
            if self._running < self.workers:
                self._running += 1
                worker = threading.Thread(target=self._run, name=f"steps-{self.name}", daemon=True)
                worker.start()
            self._cond.notify()
        request.done.wait()  # the worker always sets it, also when the step fails
        if request.error is not None:
            raise request.error
        assert request.tokens is not None
        return request.tokens

    def forget(self, policy: Any) -> None:
        """`policy`'s session is closed: stop waiting for it."""
        with self._cond:
            self._last_step.pop(policy, None)

    def _expected(self, now: float) -> int:
        """Sessions one worker waits for: its share of those that stepped in the last ACTIVE_SECONDS
        (older ones are dropped)."""
        for policy in [p for p, t in self._last_step.items() if t < now - ACTIVE_SECONDS]:
            del self._last_step[policy]
        share = -(-len(self._last_step) // self._running)  # ceil
        return min(max(share, 1), self.max_batch)

    def _take(self) -> list[_Request] | None:
        """The next batch, or None when idle for IDLE_SECONDS (the worker then ends)."""
        with self._cond:
            idle_until = time.monotonic() + IDLE_SECONDS
            while not self._pending and (left := idle_until - time.monotonic()) > 0:
                self._cond.wait(left)  # another worker may take what woke this one: wait on
            if not self._pending:
                self._running -= 1  # under the lock: a step submitted from now on starts a new worker
                return None
            now = time.monotonic()
            expected, deadline = self._expected(now), now + self.window
            while len(self._pending) < expected and (left := deadline - time.monotonic()) > 0:
                self._cond.wait(left)
            # Under load more than the share may be waiting: split what is there among the workers.
            take = min(self.max_batch, max(expected, -(-len(self._pending) // self._running)))
            batch = self._pending[:take]
            del self._pending[:take]
            return batch

    def _run(self) -> None:
        use_serving_threads()
        while (batch := self._take()) is not None:
            error: BaseException | None = None
            started = time.thread_time()
            try:
                tokens = self.step_fn([r.policy for r in batch], torch.stack([r.state for r in batch]))
            except BaseException as e:  # every caller of the batch gets it; the worker goes on
                error = e
            if self.on_batch is not None:
                self.on_batch(len(batch), time.thread_time() - started)
            for k, request in enumerate(batch):
                if error is None:
                    request.tokens = tokens[k]
                request.error = error
                request.done.set()
