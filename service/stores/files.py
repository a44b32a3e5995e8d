"""Blobs as files under the data directory, each published by one atomic rename."""

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from metacontroller.model.errors import InvalidInputError

TMP_PREFIX = ".tmp-"
"""Temporaries keep the key's name as their suffix, so writers that check an extension still work."""


class FileBlobStore:
    """Implements `BlobStore` on a local folder. Temporary files start with `.` and never match a key."""

    def __init__(self, root: Path) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        parts = key.split("/")
        # Keys are built by the service from its own ids, but a path outside the root must be impossible.
        if not key or any(p in ("", ".", "..") or p.startswith(".") for p in parts):
            raise InvalidInputError(f"invalid blob key {key!r}")
        return self.root.joinpath(*parts)

    def write(self, key: str, writer: Callable[[Path], None]) -> int:
        target = self.path(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=TMP_PREFIX, suffix=f"-{target.name}")
        os.close(fd)
        try:
            writer(Path(tmp))
            size = Path(tmp).stat().st_size
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return size

    def write_tree(self, key: str, writer: Callable[[Path], None]) -> None:
        target = self.path(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=TMP_PREFIX, suffix=f"-{target.name}"))
        try:
            writer(tmp)
            os.rename(tmp, target)  # fails if the key exists: published trees are immutable
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def exists(self, key: str) -> bool:
        return self.path(key).exists()

    def delete(self, key: str) -> None:
        target = self.path(key)
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)

    def keys(self, prefix: str) -> list[str]:
        folder = self.path(prefix)
        if not folder.is_dir():
            return []
        return sorted(f"{prefix}/{p.name}" for p in folder.iterdir() if not p.name.startswith("."))

    def remove_temporaries(self) -> None:
        """Delete what a killed writer left behind (call at startup, before any writer runs)."""
        for tmp in self.root.rglob(f"{TMP_PREFIX}*"):
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink(missing_ok=True)
