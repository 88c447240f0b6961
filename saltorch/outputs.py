"""Writing results so that no reader ever sees half a file: write beside it under a hidden name, then rename.

A rename within a folder is atomic, so a result file is either the old one, the new one, or absent; an
interrupted run leaves at most a hidden ``.name.partial`` that nothing reads.
"""

from __future__ import annotations

import os
from pathlib import Path


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    os.replace(temporary, path)
