"""stop_reason is shown by `dolfrac run` (its last line) and by the progress bar (its last
description)."""

import sys
import types
from pathlib import Path

from typer.testing import CliRunner

from dolfrac.cli import app

GRIFFITH = Path(__file__).resolve().parents[1] / "demos" / "griffith.toml"


def test_run_prints_the_stop_reason_last(monkeypatch, tmp_path):
    module = types.ModuleType("dolfrac.driver")
    module.RunError = RuntimeError
    module.run_case = lambda case, out, restart=None: {"status": "completed", "stop_reason": "step limit (3)"}
    monkeypatch.setitem(sys.modules, "dolfrac.driver", module)
    result = CliRunner().invoke(app, ["run", str(GRIFFITH), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert result.stderr.strip().splitlines()[-1] == "stopped: step limit (3)"


def test_progress_bar_ends_with_the_stop_reason():
    from dolfrac.driver import _progress

    with _progress(True, 3) as bar:
        bar.step(0)
        bar.step(1)
        bar.stop("no active tip: 1 penetrated")
        task = bar.p.tasks[0]
        assert task.description == "stopped: no active tip: 1 penetrated" and task.completed == 2
        bar.stop("failed: " + "x" * 300)
        assert len(bar.p.tasks[0].description) == len("stopped: ") + _progress.REASON_WIDTH
    with _progress(False, 3) as off:  # disabled: a no-op
        off.step(0)
        off.stop("step limit (3)")
