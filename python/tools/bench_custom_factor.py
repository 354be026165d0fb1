#!/usr/bin/env python3
"""How much slower a factor written in Python is: one problem — a 2D pose chain
of N poses, each with a position fix (a GPS-like residual on x, y) — solved with
the fix as a built-in C++ prior and as a fullslam.CustomFactor (with a Python
Jacobian, and with central differences). Prints the solve times and the time
per residual evaluation of each. docs/python.md quotes its output.

    PYTHONPATH=build/python /usr/bin/python3 python/tools/bench_custom_factor.py [N]
"""

import sys
import time

import numpy as np

import fullslam


def chain(n, fix_kind):
    rng = np.random.default_rng(1)
    g = fullslam.Graph()
    odometry_info = np.diag([100.0, 100.0, 400.0])
    for i in range(n):
        noise = rng.normal(0, 0.3, 2) if i else np.zeros(2)  # Pose 0 (the gauge) exact.
        g.add_pose(i, fullslam.Pose2(i + noise[0], noise[1], 0))
        if i:
            g.add_factor(fullslam.Factor.between_pose2(i - 1, i, fullslam.Pose2(1, 0, 0),
                                                       odometry_info))
        fix = np.array([i, 0.0])
        if fix_kind == "c++":
            # A prior on the whole pose with no weight on the heading: the same
            # residual on (x, y) as the Python factors below.
            g.add_factor(fullslam.Factor.prior_pose2(i, fullslam.Pose2(i, 0, 0),
                                                     np.diag([4.0, 4.0, 1e-12])))
            continue
        jacobian = None
        if fix_kind == "python":
            J = [np.array([[2.0, 0, 0], [0, 2.0, 0]])]
            jacobian = lambda values, J=J: J  # noqa: E731
        g.add_factor(fullslam.Factor.custom(fullslam.CustomFactor(
            [i], ["Pose2"], 2, lambda values, fix=fix: (values[0][:2] - fix) * 2.0, jacobian)))
    return g


def timed(work):
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    print(f"{n} poses, {n - 1} odometry factors, {n} position fixes")
    baseline = None
    for kind in ("c++", "python", "python, central differences"):
        g = chain(n, kind)
        start = time.perf_counter()
        summary = fullslam.Optimizer().optimize(g)
        total = time.perf_counter() - start
        residuals = min(timed(g.total_chi2) for _ in range(5))  # Every residual once.
        baseline = residuals if baseline is None else baseline
        print(f"  fix {kind:<28} solve {total:6.3f} s ({summary.iterations} iterations, "
              f"chi2 {summary.final_chi2:.2g}); every residual once {1e3 * residuals:6.2f} ms, "
              f"{1e6 * (residuals - baseline) / n:5.2f} us more per fix than in C++")


if __name__ == "__main__":
    main()
