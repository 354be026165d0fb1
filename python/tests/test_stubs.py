"""The type stub and the coverage of the suites: __init__.pyi is what
python/tools/make_stubs.py derives from the built module (regenerate it when a
binding changes), and every class the module binds is exercised by name in
some test file."""

import os
import pathlib
import re
import subprocess
import sys

import fullslam

HERE = pathlib.Path(__file__).resolve().parent
PYTHON_DIR = HERE.parent


def test_stub_is_current():
    generated = subprocess.run([sys.executable, str(PYTHON_DIR / "tools" / "make_stubs.py")], check=True,
                               capture_output=True, text=True, env=os.environ).stdout
    committed = (PYTHON_DIR / "fullslam" / "__init__.pyi").read_text()
    assert generated == committed, (
        "python/fullslam/__init__.pyi is stale: PYTHONPATH=build/python /usr/bin/python3 "
        "python/tools/make_stubs.py > python/fullslam/__init__.pyi")


def test_every_public_name_is_in_the_stub_and_exported():
    stub = (PYTHON_DIR / "fullslam" / "__init__.pyi").read_text()
    for name in fullslam.__all__:
        assert re.search(rf"^(class|def) {name}\b", stub, re.M), name


def test_every_bound_class_is_exercised():
    text = "\n".join(p.read_text() for p in HERE.glob("test_*.py") if p.name != "test_stubs.py")
    classes = [n for n in fullslam.__all__ if isinstance(getattr(fullslam, n), type)]
    missing = [n for n in classes if not re.search(rf"\b{n}\b", text)]
    # Result types a test reads without naming (an object the library returned) are
    # listed here so that adding a class makes this test ask for a test of it.
    read_only = {"CustomFactorBase", "IterationReport", "LoopClosureResult", "MergeRecord",
                 "ValidationReport", "GraphDocument",
                 "TrajectoryEvaluation"}
    assert sorted(set(missing) - read_only) == []
