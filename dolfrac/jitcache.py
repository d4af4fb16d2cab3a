"""The FFCx/DOLFINx JIT cache as dolfrac uses it.

A process that compiles a form first creates its C file ``libffcx_*.c`` as a lock;
others wait for the ``.c.cached`` marker. dolfrac waits as long as an enriched form
can take to compile on a loaded machine (``TIMEOUT``; DOLFINx waits 10 s, then fails),
e.g. the runs of a study started in parallel. A process killed while compiling (a
test timeout, an out-of-memory kill, a native crash) leaves its lock behind, and every
later process would wait ``TIMEOUT`` on it and fail: a lock older than ``TIMEOUT``
without its marker can no longer be completed by anyone, and is set aside
(renamed ``.c.stale``) when dolfrac is imported.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from dolfinx import jit

TIMEOUT = 900  # s


def clear_stale_locks(cache_dir: Path, age: float = TIMEOUT) -> list[Path]:
    """Rename the compile locks in ``cache_dir`` older than ``age`` (s) whose
    compilation never finished; returns the locks set aside."""
    stale = []
    now = time.time()
    for c in Path(cache_dir).glob("libffcx_*.c"):
        try:
            if not c.with_suffix(".c.cached").exists() and now - c.stat().st_mtime > age:
                os.replace(c, c.with_suffix(".c.stale"))
                stale.append(c)
        except OSError:  # another process completed or set it aside meanwhile
            continue
    return stale


def configure() -> None:
    """Set dolfrac's JIT wait and clear the stale locks of the default cache."""
    opts = jit.DOLFINX_DEFAULT_JIT_OPTIONS
    opts["timeout"] = (TIMEOUT, opts["timeout"][1])
    clear_stale_locks(Path(str(opts["cache_dir"][0])).expanduser())
