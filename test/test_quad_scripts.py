"""scripts/bench and scripts/bench_plant start with an sh/Python polyglot header that runs them with the
project's venv when invoked directly (the numba kernels live there; a bare `#!/usr/bin/env python3` ran the
system Python without numba). The header is executed here in a throw-away tree, not the benchmarks."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEADER = ['#!/bin/sh',
          '\'\'\'\'true; v="$(dirname "$0")/../.venv/bin/python"; [ -x "$v" ] && exec "$v" "$0" "$@"; '
          'exec python3 "$0" "$@" # \'\'\'']
SCRIPTS = ["bench", "bench_plant"]


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_has_the_polyglot_header_and_reports_its_interpreter(name):
    path = ROOT / "scripts" / name
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[:2] == HEADER
    assert os.access(path, os.X_OK)
    compile(text, str(path), "exec")                  # the header is a Python string statement
    assert "engine:" in text and "sys.executable" in text


def _probe(tmp_path, with_venv):
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    probe = scripts / "probe"
    probe.write_text("\n".join(HEADER) + '\nimport sys\nprint(sys.executable, *sys.argv[1:])\n', encoding="utf-8")
    probe.chmod(0o755)
    if with_venv:
        (tmp_path / ".venv" / "bin").mkdir(parents=True)
        os.symlink(sys.executable, tmp_path / ".venv" / "bin" / "python")
    return subprocess.run([str(probe), "a b", "c"], capture_output=True, text=True, timeout=30, cwd="/")


def test_header_runs_the_venv_python_from_any_directory(tmp_path):
    r = _probe(tmp_path, with_venv=True)
    assert r.returncode == 0, r.stderr
    assert os.path.normpath(r.stdout.split()[0]) == str(tmp_path / ".venv" / "bin" / "python")
    assert r.stdout.rstrip().endswith("a b c") and "not found" not in r.stderr


def test_header_falls_back_to_python3_without_a_venv(tmp_path):
    r = _probe(tmp_path, with_venv=False)
    assert r.returncode == 0, r.stderr
    assert ".venv" not in r.stdout.split()[0]
