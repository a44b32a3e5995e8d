"""Compile an uploaded MJCF in a child process, under memory and time limits, before the server touches it.

A few hundred bytes of valid MJCF can ask MuJoCo for more than any server has: a 40,000 x 40,000 height
field (6.4 GB), a 60,000-pixel builtin texture (10 GB), 20,000 replicated bodies (minutes of compiling).
Compiled in the server's process, one such upload would kill or stall it. The child compiles with
`compile_mjcf`, so it refuses everything the server would, and on top of that a compilation that needs
more memory or time than the limits; only then does the server compile the XML itself.
"""

import os
import resource
import subprocess
import sys
import threading
from dataclasses import dataclass

from metacontroller.model.embodiment.mjcf import compile_mjcf
from metacontroller.model.errors import InvalidMJCFError

_REFUSED = 3
"""The child's exit status when `compile_mjcf` refused the XML (its message on stdout)."""
_CHILDREN = threading.BoundedSemaphore(2)
"""Children compiling at once: concurrent uploads wait instead of adding up their memory limits."""


@dataclass(frozen=True)
class CompileLimits:
    seconds: float = 10.0
    """Wall-clock time of the whole child (its start, ~1 s, included)."""
    memory_bytes: int = 2 << 30
    """Address space of the child (Python and MuJoCo take ~0.3 GB of it)."""


def check_compiles_within(xml: str | bytes, limits: CompileLimits) -> None:
    """Compile `xml` (without assets, as uploads come) in a child process under `limits`. Raises
    InvalidMJCFError with what the child refused, or with the limit that a compilation exceeded."""
    data = xml.encode() if isinstance(xml, str) else xml
    # One thread for every numeric library: their per-thread buffers would count against the limit.
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "metacontroller.model.embodiment.sandbox", str(limits.memory_bytes)]
    try:
        with _CHILDREN:
            child = subprocess.run(command, input=data, capture_output=True, timeout=limits.seconds, env=env)
    except subprocess.TimeoutExpired:
        raise InvalidMJCFError(f"MJCF did not compile within {limits.seconds:g} s") from None
    if child.returncode == _REFUSED:
        raise InvalidMJCFError(child.stdout.decode(errors="replace"))
    if child.returncode != 0:
        raise InvalidMJCFError(f"MJCF did not compile within {limits.memory_bytes / 2**30:g} GiB of memory "
                               f"(the compiling process ended with status {child.returncode})")  # fmt: skip


def _child(memory_bytes: int) -> int:
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    try:
        compile_mjcf(sys.stdin.buffer.read())
    except InvalidMJCFError as e:
        sys.stdout.write(str(e))
        return _REFUSED
    return 0


if __name__ == "__main__":
    sys.exit(_child(int(sys.argv[1])))
