"""The system's C compiler, as runners/fused_layer.py builds its kernel with it.

Torch-free, so that the spec check (runners/validation.py) can ask whether one
is there before any job runs, and the build uses the same answer.
"""
from __future__ import annotations

import os
import shlex
import shutil


def command(compiler: str | None = None) -> list[str]:
    """The compiler's command line: ``compiler``, else ``$CC``, else ``cc``, split as a shell would."""
    return shlex.split(compiler or os.environ.get("CC") or "cc")


def found(compiler: str | None = None) -> bool:
    """Whether :func:`command`'s program is on PATH (or an existing path)."""
    cc = command(compiler)
    return bool(cc) and shutil.which(cc[0]) is not None
