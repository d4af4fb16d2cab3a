"""A compile lock left by a killed process is set aside; live locks and finished
compilations are kept (``jitcache``)."""

import os
import time

from dolfrac import jitcache


def test_only_locks_older_than_the_wait_without_their_marker_are_set_aside(tmp_path):
    old = time.time() - 2 * jitcache.TIMEOUT
    stale, live, done = (tmp_path / f"libffcx_forms_{n}.c" for n in ("stale", "live", "done"))
    for c in (stale, live, done):
        c.write_text("")
    (tmp_path / "libffcx_forms_done.c.cached").write_text("")
    os.utime(stale, (old, old))
    os.utime(done, (old, old))
    assert jitcache.clear_stale_locks(tmp_path) == [stale]
    assert not stale.exists() and stale.with_suffix(".c.stale").exists()
    assert live.exists() and done.exists()
