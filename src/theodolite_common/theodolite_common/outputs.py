"""Where the offline tools write: checked before the work starts, written whole or not
at all, so a failed command leaves no file that looks like a result and never
truncates the file it was about to replace.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from pathlib import Path


def finite_json(value):
    """``value`` with every non-finite float as the string "nan", "inf" or "-inf",
    through dicts, lists and tuples: strict JSON has no NaN or infinity (a refused
    candidate's ITAE is inf)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


class OutputError(ValueError):
    """An output path the command cannot write; the message names it and why."""


def _first_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if p.exists():
            return p
    return Path(".")


def check_dir(path, _target=None) -> Path:
    """``path`` as a folder the command may create or fill; raises :class:`OutputError`."""
    path = Path(path)
    target = path if _target is None else _target
    base = _first_existing(path)
    if not base.is_dir():
        where = "is a file" if base == target else f"{base} is a file"
        raise OutputError(f"{target}: {where}, not a folder")
    # a real write, not os.access: root passes access checks on read-only mounts
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=base)
    except OSError as err:
        raise OutputError(f"{target}: cannot write in {base} ({err.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return path


def check_new_dir(path) -> Path:
    """``path`` as a folder the command creates: absent, or an empty folder."""
    path = check_dir(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise OutputError(f"{path}: already exists; name a new folder")
    return path


def check_file(path) -> Path:
    """``path`` as a file the command may create or replace; raises :class:`OutputError`."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, not a file")
    check_dir(path.parent, _target=path)
    return path


@contextlib.contextmanager
def replacing(path):
    """Yield a scratch path beside ``path``; on success it replaces ``path`` at once,
    on an exception it is removed and ``path`` is left as it was."""
    path = check_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
