"""The dolfrac command line: exit codes, messages, and no heavy imports at start-up.

The solver-side modules (dolfrac.driver, dolfrac.verification, dolfrac.bench) are
replaced by small test doubles in sys.modules, so these tests check the CLI only.
"""

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dolfrac.cli import app

ROOT = Path(__file__).resolve().parents[1]
GRIFFITH = ROOT / "demos" / "griffith.toml"
BAD = """
[case]
name = "bad"
kind = "static"

[mesh]
generator = "plate"
params = { width = 10.0, height = 10.0, h = 0.5 }

[material]
E = -3e9
nu = 0.2

[[bc]]
boundary = "bottom"
type = "fixed"
"""

runner = CliRunner()


@pytest.fixture
def bad_case(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD)
    return path


def fake_module(monkeypatch, name, **attrs):
    module = types.ModuleType(name)
    module.__dict__.update(attrs)
    monkeypatch.setitem(sys.modules, name, module)
    return module


def test_help():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for command in ("run", "verify", "bench"):
        assert command in result.output


def test_help_is_fast_and_imports_no_solver_stack():
    code = ("import sys; sys.argv = ['dolfrac', '--help']\n"
            "import dolfrac.cli\n"
            "heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('dolfinx', 'petsc4py', 'ufl', 'ffcx', 'gmsh'))\n"
            "print(heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    proc = subprocess.run([sys.executable, "-m", "dolfrac.cli", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "verify" in proc.stdout


def test_run_invalid_case_exits_2_and_creates_nothing(bad_case, tmp_path, monkeypatch):
    called = []
    fake_module(monkeypatch, "dolfrac.driver", RunError=RuntimeError,
                run_case=lambda case, out, restart=None: called.append(out))
    out_dir = tmp_path / "D"
    result = runner.invoke(app, ["run", str(bad_case), "--out", str(out_dir)])
    assert result.exit_code == 2
    assert "material.E: must be > 0 (got -3e9)" in result.stderr
    assert "Traceback" not in result.output
    assert not out_dir.exists() and not called


def test_run_invalid_case_in_a_subprocess(bad_case, tmp_path):
    out_dir = tmp_path / "D"
    proc = subprocess.run([sys.executable, "-m", "dolfrac.cli", "run", str(bad_case),
                           "--out", str(out_dir)], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path)
    assert proc.returncode == 2
    assert "material.E" in proc.stderr and "Traceback" not in proc.stderr
    assert not out_dir.exists() and not (tmp_path / "results").exists()


def test_run_missing_file_exits_2(tmp_path):
    result = runner.invoke(app, ["run", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2 and "no such file" in result.stderr


def test_run_calls_the_driver_with_the_default_out_dir(tmp_path, monkeypatch):
    calls = []

    def run_case(case, out_dir, restart=None):
        calls.append((case.name, Path(out_dir)))
        return {"K_I": 1.8e6, "steps": 1}

    fake_module(monkeypatch, "dolfrac.driver", RunError=RuntimeError, run_case=run_case)
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["run", str(GRIFFITH)])
    assert result.exit_code == 0, result.output
    assert calls == [("griffith", Path("results") / "griffith")]
    result = runner.invoke(app, ["run", str(GRIFFITH), "--out", "elsewhere"])
    assert result.exit_code == 0 and calls[-1][1] == Path("elsewhere")


def test_run_error_exits_1(monkeypatch):
    class RunError(Exception):
        pass

    def run_case(case, out_dir, restart=None):
        raise RunError("Newton did not converge")

    fake_module(monkeypatch, "dolfrac.driver", RunError=RunError, run_case=run_case)
    result = runner.invoke(app, ["run", str(GRIFFITH), "--out", "unused"])
    assert result.exit_code == 1
    assert "Newton did not converge" in result.stderr


def rows(case, ok=True):
    return {"case": case, "quantity": "K_I", "value": 1.0, "reference": 1.0,
            "rel_error": 0.0 if ok else 0.5, "tolerance": 0.015, "pass": ok}


def test_verify_prints_json_lines_and_fails_on_a_failed_quantity(monkeypatch):
    seen = []

    def run(names):
        seen.append(list(names))
        yield rows(names[0])
        yield rows(names[-1], ok=names[-1] != "sneddon")

    fake_module(monkeypatch, "dolfrac.verification", NAMES=["griffith", "sneddon"], run=run,
                study=lambda name: iter([rows(name)]))
    result = runner.invoke(app, ["verify", "griffith", "--json-only"])
    assert result.exit_code == 0, result.output
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["case"] for r in lines] == ["griffith", "griffith"] and seen == [["griffith"]]
    assert "dolfrac verify" not in result.stderr  # no table with --json-only

    result = runner.invoke(app, ["verify"])  # all names
    assert result.exit_code == 1 and seen[-1] == ["griffith", "sneddon"]
    assert "FAIL" in result.stderr

    result = runner.invoke(app, ["verify", "--study", "griffith"])
    assert result.exit_code == 0 and json.loads(result.stdout)["case"] == "griffith"

    result = runner.invoke(app, ["verify", "--list"])
    assert result.exit_code == 0 and result.stdout.split() == ["griffith", "sneddon"]

    assert runner.invoke(app, ["verify", "nosuch"]).exit_code == 2
    assert runner.invoke(app, ["verify", "griffith", "--study", "griffith"]).exit_code == 2


def test_bench_passes_the_options(monkeypatch, tmp_path):
    calls = []
    fake_module(monkeypatch, "dolfrac.bench", run=lambda **kw: calls.append(kw))
    result = runner.invoke(app, ["bench", "--sizes", "100,200", "--hydraulic",
                                 "--json", str(tmp_path / "b.json")])
    assert result.exit_code == 0, result.output
    assert calls == [{"sizes": [100, 200], "propagation": False, "hydraulic": True, "two_hf": False,
                      "json_path": tmp_path / "b.json"}]
    assert runner.invoke(app, ["bench", "--sizes", "a,b"]).exit_code == 2


def test_missing_dolfinx_is_a_message_not_a_traceback(monkeypatch):
    import dolfrac.cli as cli

    real = cli.importlib.import_module

    def import_module(name, *args):
        if name == "dolfrac.bench":
            exc = ModuleNotFoundError("No module named 'dolfinx'")
            exc.name = "dolfinx"
            raise exc
        return real(name, *args)

    monkeypatch.setattr(cli.importlib, "import_module", import_module)
    result = runner.invoke(app, ["bench"])
    assert result.exit_code == 1
    assert "needs DOLFINx" in result.stderr and "wheels" in result.stderr


# ------------------------------------------------------------ hostile inputs: exit 2, one line
PROPAGATION = (ROOT / "demos" / "griffith.toml").read_text().replace(
    'kind = "static"', 'kind = "propagation"') + "\n[propagation]\nincrement = 0.1\nmax_steps = 8\n"


@pytest.fixture
def driver_calls(monkeypatch):
    """A stand-in driver that records (case, out_dir, restart) and runs nothing."""
    calls = []
    fake_module(monkeypatch, "dolfrac.driver", RunError=RuntimeError,
                run_case=lambda case, out, restart=None: calls.append((case, out, restart)) or {})
    return calls


def refused(args, option, driver_calls) -> str:
    """Run ``dolfrac run ARGS``: it must exit 2 with lines that each name ``option``, no
    traceback, and not call the driver. Returns stderr."""
    result = runner.invoke(app, ["run", *map(str, args)])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and not driver_calls
    lines = result.stderr.strip().splitlines()
    assert lines and all(line.startswith(option) for line in lines), lines
    return result.stderr


def test_out_that_is_a_file_or_under_a_file(tmp_path, driver_calls):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out in (afile, afile / "sub", Path("/dev/null"), Path("/dev/null/sub")):
        msg = refused([GRIFFITH, "--out", out], f"--out {out}", driver_calls)
        assert "exists and is not a folder" in msg
    (tmp_path / "D").mkdir()
    (tmp_path / "D" / "steps").write_text("x")  # the driver writes OUT/steps/
    assert "D/steps exists and is not a folder" in refused([GRIFFITH, "--out", tmp_path / "D"], "--out",
                                                          driver_calls)
    assert afile.read_text() == "x"


def test_out_that_cannot_be_written_even_by_root(driver_calls):
    if not Path("/proc/self").is_dir():
        pytest.skip("needs Linux /proc (a folder nobody can create files in)")
    for out in (Path("/proc/dolfrac-out"), Path("/proc/self/dolfrac-out/sub")):
        msg = refused([GRIFFITH, "--out", out], f"--out {out}", driver_calls)
        assert "cannot create files in /proc" in msg


def test_out_in_a_read_only_folder(tmp_path, driver_calls):
    if os.geteuid() == 0:
        pytest.skip("root writes into a chmod 555 folder; test_out_that_cannot_be_written_even_by_root "
                    "covers a folder that cannot be written")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for out in (ro, ro / "sub"):
            assert "cannot create files in" in refused([GRIFFITH, "--out", out], "--out", driver_calls)
    finally:
        ro.chmod(0o755)


def test_out_is_checked_without_leaving_anything(tmp_path, driver_calls):
    result = runner.invoke(app, ["run", str(GRIFFITH), "--out", str(tmp_path / "new" / "D")])
    assert result.exit_code == 0, result.output
    assert list(tmp_path.iterdir()) == [] and driver_calls[0][1] == tmp_path / "new" / "D"


def test_restart_file_problems(tmp_path, driver_calls):
    case = tmp_path / "prop.toml"
    case.write_text(PROPAGATION)
    state = tmp_path / "state.json"
    good = {"step": 2, "kind": "propagation", "strategy": {}, "kinks": [], "kink_corrections": 0, "cracks": [{"points": [[-1.1, 0.0], [1.0, 0.0], [1.1, 0.0]], "tip_start": True,
                                   "tip_end": True, "kind": "HF", "state": ["active", "active"]}],
            "penetrated": []}
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for content, expected in (("not json", "not valid JSON"),
                              ({k: v for k, v in good.items() if k != "penetrated"}, "penetrated: required"),
                              (good | {"step": 99}, "step: must be an integer from 0 to"),
                              (fifo, "is not a regular file"),
                              (tmp_path / "missing.json", "no such file")):
        path = content if isinstance(content, Path) else state
        if not isinstance(content, Path):
            state.write_text(content if isinstance(content, str) else json.dumps(content))
        assert expected in refused([case, "--out", tmp_path / "D", "--restart", path],
                                   f"--restart {path}", driver_calls)
    state.write_text(json.dumps(good))
    assert "a static case has no steps" in refused([GRIFFITH, "--out", tmp_path / "D", "--restart", state],
                                                   "--restart", driver_calls)
    result = runner.invoke(app, ["run", str(case), "--out", str(tmp_path / "D"), "--restart", str(state)])
    assert result.exit_code == 0, result.output
    assert driver_calls[0][2] == state and not (tmp_path / "D").exists()


def test_petsc_options_from_the_command_line_over_the_case_file(tmp_path, driver_calls):
    case = tmp_path / "case.toml"
    case.write_text(GRIFFITH.read_text() + '\n[solver]\nprefix = "p_"\n[solver.petsc_options]\n'
                                           'snes_rtol = 1e-8\npc_type = "lu"\n')
    out = ["--out", str(tmp_path / "D")]
    result = runner.invoke(app, ["run", str(case), *out, "--petsc", "-ksp_monitor -snes_rtol 1e-9",
                                 "--", "-snes_atol", "-1e-12", "-ksp_view", "::ascii_info"])
    assert result.exit_code == 0, result.output
    given = driver_calls[0][0].solver
    assert dict(given.petsc_options) == {"snes_rtol": "1e-9", "pc_type": "lu", "ksp_monitor": "",
                                         "snes_atol": "-1e-12", "ksp_view": "::ascii_info"}
    assert given.prefix == "p_"
    driver_calls.clear()
    msg = refused([case, *out, "--petsc", "-ksp_view :../elsewhere.txt"], "--petsc: -ksp_view:", driver_calls)
    assert "writes to the file '../elsewhere.txt'" in msg
    assert "got 'ksp_rtol'" in refused([case, *out, "--", "ksp_rtol", "1"], "--petsc:", driver_calls)
    assert "closing quotation" in refused([case, *out, "--petsc", "-ksp_type 'cg"], "--petsc:", driver_calls)


GOOD = BAD.replace("E = -3e9", "E = 3e9")
MEETING = "[[crack]]\npoints = [[-1.0, 0.0], [1.0, 0.0]]\n[[crack]]\npoints = [[1.0, 0.0], [1.0, 1.0]]\n"


@pytest.mark.parametrize("make, expected", [
    (lambda p: os.mkfifo(p), "is not a regular file"),  # no writer: reading it would block
    (lambda p: p.write_text(GOOD + MEETING), "crack[1]: an end of crack[1] meets an end of crack[0]"),
    (lambda p: p.write_text(GOOD.replace("h = 0.5", "h = 1e-5")), "mesh: the mesh would have about"),
])
def test_hostile_case_files_in_a_subprocess(tmp_path, make, expected):
    case = tmp_path / "case.toml"
    make(case)
    out_dir = tmp_path / "D"
    proc = subprocess.run([sys.executable, "-m", "dolfrac.cli", "run", str(case), "--out", str(out_dir)],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and expected in proc.stderr and "Traceback" not in proc.stderr
    assert not out_dir.exists()


def test_bench_scaling_refuses_unknown_cases_and_ranks():
    result = runner.invoke(app, ["bench", "--scaling", "--cases", "griffith,nope"])
    assert result.exit_code == 2 and "--cases" in result.output and "two_stage" in result.output
    result = runner.invoke(app, ["bench", "--scaling", "--ranks", "0"])
    assert result.exit_code == 2 and "--ranks" in result.output
