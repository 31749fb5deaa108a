"""Import ``mujoco.mjx`` without the notices its optional Warp backend prints.

``mujoco.mjx``'s import tries ``warp`` and ``mujoco_warp`` (an optional GPU backend this project does
not use) and, when they are missing, ``print``s "Failed to import warp: ..." to stdout; there is no
setting to turn that off. New users read it as a broken install. Exactly those lines are dropped;
anything else the import prints still reaches stdout.
"""

from __future__ import annotations

import contextlib
import io
import sys
from typing import Iterator

NOTICE_PREFIXES = ("Failed to import warp:", "Failed to import mujoco_warp:")


@contextlib.contextmanager
def quiet_mjx_import() -> Iterator[None]:
    """Hold back stdout inside the block, then pass on every line but the Warp notices."""
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer):
            yield
    finally:
        kept = [line for line in buffer.getvalue().splitlines(keepends=True)
                if not line.startswith(NOTICE_PREFIXES)]
        if kept:
            sys.stdout.write("".join(kept))
            sys.stdout.flush()
