"""The Done-when figures on the shared datasets: the Python optimisation of
INTEL and sphere2500 gives the CLI's χ² exactly (same reading, initialisation
and default options as `fullslam optimize`), and Python's marginals equal the
C++ Optimizer's and Mapper's (computed by fullslam_python_marginals_reference,
a small C++ program). The marginals are compared to 1e-9 relative, not bit for
bit: the library's own marginals move by up to ~1.2e-10 relative with the heap
layout (the C++ program alone, run under MALLOC_MMAP_THRESHOLD_=4096, prints
different last digits; it is clean under valgrind, so no uninitialised read:
the BLAS under CHOLMOD picks kernels by the alignment of its buffers), and
Python's heap is laid out differently (seen: 1.3e-12 relative)."""

import json
import os
import subprocess

import numpy as np
import pytest

import fullslam


def cli_final_chi2(cli, path, tmp_path):
    out, summary = tmp_path / "out.g2o", tmp_path / "summary.json"
    subprocess.run([cli, "optimize", path, "-o", str(out), "--json", str(summary), "-q"],
                   check=True, capture_output=True)
    return json.loads(summary.read_text())["final_chi2"]


def python_solve(path):
    g = fullslam.read_graph(path)
    fullslam.initialize(g, "auto")  # What `fullslam optimize` does (--init auto).
    return g, fullslam.Optimizer().optimize(g)


@pytest.mark.parametrize("relative", ["pose2d/se-sync/intel.g2o", "pose3d/se-sync/sphere2500.g2o"],
                         ids=["intel", "sphere2500"])
def test_python_chi2_equals_the_cli(relative, dataset, cli, tmp_path):
    path = dataset(relative)
    _, summary = python_solve(path)
    assert summary.termination == "converged"
    assert summary.final_chi2 == cli_final_chi2(cli, path, tmp_path)  # Exactly.


def reference_marginals(path, keys):
    program = os.environ.get("FULLSLAM_MARGINALS_REFERENCE")
    if not program:
        pytest.skip("FULLSLAM_MARGINALS_REFERENCE not set (run through ctest)")
    lines = subprocess.run([program, path] + [str(k) for k in keys], check=True,
                           capture_output=True, text=True).stdout.splitlines()
    parsed = {}
    for line in lines:
        words = line.split()
        if words[0] == "final_chi2":
            parsed["final_chi2"] = float(words[1])
            continue
        rows, cols = int(words[2]), int(words[3])
        parsed[(words[0], words[1])] = np.array([float(w) for w in words[4:]]).reshape(rows, cols)
    return parsed


def test_python_marginals_equal_cpp(dataset):
    path = dataset("pose2d/se-sync/intel.g2o")
    keys = [10, 500, 1200]
    reference = reference_marginals(path, keys)
    g, summary = python_solve(path)
    assert summary.final_chi2 == reference["final_chi2"]
    optimizer_marginals = fullslam.Optimizer().marginals(g, keys)
    mapper = fullslam.Mapper.from_graph(g)
    def same(a, b):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max())

    for key, cov in zip(keys, optimizer_marginals):
        same(cov, reference[("optimizer", str(key))])
        same(mapper.marginal(key), reference[("mapper", str(key))])
    same(fullslam.Optimizer().joint_marginal(g, keys), reference[("joint", "all")])
