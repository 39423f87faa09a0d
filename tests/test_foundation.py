"""The project's skeleton: console scripts, DOLFINx-free imports, set-up helpers, atomic writes."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdt_pipeline.io import atomic_write, atomic_write_json, dumps_json

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SCRIPTS = ["sdt-analyze", "sdt-fit", "sdt-model", "sdt-synth"]


@pytest.mark.parametrize("script", SCRIPTS)
def test_console_script_answers_help(script):
    exe = shutil.which(script, path=str(BIN)) or shutil.which(script)
    assert exe, f"{script} is not installed"
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert script in out.stdout


@pytest.mark.parametrize("script", SCRIPTS)
def test_console_script_says_its_version(script):
    import sdt_pipeline

    exe = shutil.which(script, path=str(BIN)) or shutil.which(script)
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == f"{script} {sdt_pipeline.__version__}\n"


def test_the_package_lists_its_version_before_it_is_looked_up():
    code = "import sdt_pipeline as s; assert '__version__' in dir(s); print(s.__version__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip()


def test_console_script_output_is_whole_after_the_fast_exit(sample, capsys):
    from sdt_pipeline.cli import analyze

    assert analyze.main([str(sample), "--list"]) == 0
    listing = capsys.readouterr().out
    done = subprocess.run(
        [str(BIN / "sdt-analyze"), str(sample), "--list"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == listing and listing.count("\n") > 3
    missing = sample / "no such folder"
    failed = subprocess.run(
        [str(BIN / "sdt-analyze"), str(missing)], capture_output=True, text=True, timeout=120
    )
    assert failed.returncode == 2 and str(missing) in failed.stderr
    assert len(failed.stderr.splitlines()) == 1


def test_a_program_started_with_standard_output_closed():
    exe = str(BIN / "sdt-model")
    done = subprocess.run(
        ["bash", "-c", f"'{exe}' biaxial --beta 2 --alpha 5 >&-"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (done.returncode, done.stderr) == (0, "")


def test_exit_process_flushes_then_skips_the_teardown():
    code = (
        "import atexit, sys\n"
        "atexit.register(print, 'teardown')\n"
        "from sdt_pipeline.cli._common import exit_process\n"
        "print('out', end='')\n"
        "print('err', end='', file=sys.stderr)\n"
        "exit_process(3)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout, done.stderr) == (3, "out", "err")


def test_exit_process_waits_for_a_thread_still_working():
    code = (
        "import threading, time\n"
        "from sdt_pipeline.cli._common import exit_process\n"
        "def work():\n"
        "    time.sleep(0.3)\n"
        "    print('finished', flush=True)\n"
        "threading.Thread(target=work).start()\n"
        "exit_process(0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout) == (0, "finished\n")


def test_exit_process_leaves_an_mpi_process_to_the_interpreter(monkeypatch):
    import types

    from sdt_pipeline.cli._common import exit_process

    monkeypatch.setitem(sys.modules, "mpi4py", types.ModuleType("mpi4py"))
    with pytest.raises(SystemExit) as ended:
        exit_process(1)
    assert ended.value.code == 1


BLOCK_FEM = (
    "import sys\n"
    "for m in ('dolfinx', 'dolfinx_solver', 'petsc4py', 'mpi4py', 'ufl', 'basix'):\n"
    "    sys.modules[m] = None\n"
)


def test_packages_import_without_dolfinx():
    code = BLOCK_FEM + (
        "import sdt_pipeline, solver\n"
        "import sdt_pipeline.cli.analyze, sdt_pipeline.cli.fit\n"
        "import sdt_pipeline.cli.model, sdt_pipeline.cli.synth\n"
        "from solver._dolfinx import import_dolfinx\n"
        "assert not solver.fem_available()\n"
        "try:\n"
        "    import_dolfinx('the FE sweep')\n"
        "except solver.FEMUnavailableError as e:\n"
        "    msg = str(e)\n"
        "    assert \"'fem' extra\" in msg and 'the FE sweep' in msg, msg\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
        "loaded = [m for m in ('dolfinx', 'petsc4py', 'mpi4py') if sys.modules.get(m)]\n"
        "assert not loaded, loaded\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_petsc_leaves_signals_to_python():
    # PETSc's handlers ended a whole run through MPI_Abort on a closed pipe (`| head`: exit
    # 15, nothing written); Python's own handling now: a BrokenPipeError, exit 1
    solver = pytest.importorskip("solver")
    if not solver.fem_available():
        pytest.skip("DOLFINx is not installed")
    code = (
        "import sys\n"
        "from solver._dolfinx import import_dolfinx\n"
        "import_dolfinx()\n"
        "from petsc4py import PETSc\n"
        "assert PETSc.Options().hasName('no_signal_handler')\n"
        "for i in range(10 ** 6):\n"
        "    print(i)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout.readline() == b"0\n"  # (PETSc's option set: the lines come)
    proc.stdout.close()  # the reader goes, as `| head` does
    assert proc.wait(timeout=120) == 1


def test_top_level_imports_do_not_load_dolfinx():
    code = (
        "import sys, sdt_pipeline, solver\n"
        "bad = [m for m in ('dolfinx', 'petsc4py', 'mpi4py') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def _fake(path: Path, body: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(0o755)
    return path


def _find_python(env_extra: dict, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {"PATH": f"{tmp_path / 'shims'}:/usr/bin:/bin", "HOME": str(tmp_path)}
    env.update(env_extra)
    return subprocess.run(
        ["bash", str(ROOT / "tools" / "find-python")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )


def test_find_python_skips_failing_shims_and_uses_pyenv(tmp_path):
    # shims that exist but fail, like pyenv's when their version is not selected
    for name in ("python3.13", "python3.12", "python3"):
        _fake(tmp_path / "shims" / name, "echo 'pyenv: not selected' >&2; exit 127")
    root = tmp_path / "pyenv"
    _fake(root / "versions" / "3.99.0" / "bin" / "python3", "exit 1")  # broken interpreter
    good = root / "versions" / "3.12.9" / "bin" / "python3"
    good.parent.mkdir(parents=True)
    good.symlink_to(sys.executable)
    out = _find_python({"PYENV_ROOT": str(root)}, tmp_path)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).resolve() == Path(sys.executable).resolve()


def test_find_python_says_what_to_install(tmp_path):
    _fake(tmp_path / "shims" / "python3", "exit 1")
    out = _find_python({"PYENV_ROOT": str(tmp_path / "none")}, tmp_path)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "3.12" in lines[0]


def test_find_python_honours_PYTHON(tmp_path):
    out = _find_python({"PYTHON": sys.executable, "PYENV_ROOT": str(tmp_path)}, tmp_path)
    assert out.returncode == 0
    assert Path(out.stdout.strip()).resolve() == Path(sys.executable).resolve()


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "sub" / "result.json"
    atomic_write_json(target, {"a": 1})

    def boom(p):
        p.write_text("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in target.parent.iterdir()] == ["result.json"]


def test_atomic_write_honours_umask(tmp_path):
    old = os.umask(0o022)
    try:
        target = atomic_write_json(tmp_path / "r.json", {})
    finally:
        os.umask(old)
    assert target.stat().st_mode & 0o777 == 0o644


def test_json_of_numpy_and_nan():
    text = dumps_json({"x": np.float64(1.5), "v": np.arange(3), "bad": math.nan, "p": Path("a")})
    assert json.loads(text) == {"x": 1.5, "v": [0, 1, 2], "bad": None, "p": "a"}


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    assert "make test" in ci and "make test" in readme and "make demo" in readme
    assert os.access(ROOT / ".ci" / "run", os.X_OK)
