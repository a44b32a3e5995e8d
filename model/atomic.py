"""Atomic file writes: readers see the old file or the new one, never a partial one; a resumed run's log
rewound to its checkpoint that way."""

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def write_atomically(path: str | Path, write: Callable[[str], None]) -> None:
    """Call `write(temp_path)` on a unique temporary file beside `path`, then rename it over `path`.

    The temporary file is unique per call (threads and processes never collide) and removed on failure.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; the file is meant to be read by others
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def drop_lines_after(path: Path, step: int, step_of: Callable[[str], int], header: int = 0) -> None:
    """Keep the first `header` lines of `path` and the others whose `step_of(line)` is at most `step`.

    A run killed between checkpoints has logged steps past its last one, which its resumption logs again.
    """
    if path.exists():
        lines = path.read_text().splitlines()
        kept = lines[:header] + [line for line in lines[header:] if step_of(line) <= step]
        text = "".join(line + "\n" for line in kept)

        def write(tmp: str) -> None:
            Path(tmp).write_text(text)

        write_atomically(path, write)
