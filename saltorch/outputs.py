"""Writing results so that no reader ever sees half a file: write beside it under a hidden name, then rename.

A rename within a folder is atomic, so a result file is either the old one, the new one, or absent; an
interrupted run leaves at most a hidden ``.name.partial`` that nothing reads. Folders of results are staged
the same way and moved into place by :func:`publish_folder`.
"""

from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path

__all__ = [
    "publish_folder",
    "write_text",
]


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    os.replace(temporary, path)


def publish_folder(staging: str | os.PathLike, target: str | os.PathLike) -> None:
    """Move a finished ``staging`` folder to ``target``, replacing an older ``target`` only once the new one is
    whole (the old one is moved aside first, then removed)."""
    staging, target = Path(staging), Path(target)
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
        os.replace(target, old)
        os.replace(staging, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, target)
