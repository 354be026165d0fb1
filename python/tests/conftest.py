"""Shared fixtures of the fullslam pytest suites.

The shared benchmark datasets are found as the C++ tests find them:
$FULLSLAM_DATASETS, else ../shared/datasets beside the source tree; tests that
need them skip with a message when they are absent.
"""

import os
import pathlib
import shutil

import pytest

SOURCE_DIR = pathlib.Path(
    os.environ.get("FULLSLAM_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))


def datasets_dir():
    env = os.environ.get("FULLSLAM_DATASETS", "")
    path = pathlib.Path(env) if env else SOURCE_DIR.parent / "shared" / "datasets"
    return path if path.is_dir() else None


@pytest.fixture
def dataset():
    """dataset("pose2d/se-sync/intel.g2o") -> its path, or the test skips."""
    def find(relative):
        root = datasets_dir()
        if root is None or not (root / relative).is_file():
            pytest.skip("shared datasets not found (set FULLSLAM_DATASETS or place them at "
                        "../shared/datasets); skipping")
        return str(root / relative)
    return find


@pytest.fixture
def cli():
    """The `fullslam` command-line program of this build, or the test skips."""
    path = os.environ.get("FULLSLAM_CLI") or shutil.which("fullslam")
    if not path:
        pytest.skip("the fullslam CLI was not built (FULLSLAM_CLI unset)")
    return path


@pytest.fixture
def test_data():
    return SOURCE_DIR / "tests" / "data"
