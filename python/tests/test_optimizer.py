"""Optimizer, OptimizerOptions, GncSchedule, Summary, IterationReport,
LoopClosureResult, InitReport: keyword options of the C++ names, the solve,
its failures as exceptions, the callback, GIL release and Ctrl-C."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import fullslam


def loop_with_false_closure():
    """A 2D loop of 40 poses with true closures and one false one."""
    rng = np.random.default_rng(3)
    g = fullslam.Graph()
    truth = [fullslam.Pose2(10 * np.cos(a), 10 * np.sin(a), a + np.pi / 2)
             for a in np.linspace(0, 2 * np.pi, 40, endpoint=False)]
    info = np.diag([400.0, 400.0, 2500.0])
    estimate = truth[0]
    g.add_pose(0, estimate)
    for i in range(1, 40):
        z = truth[i - 1].between(truth[i]).plus(rng.normal(0, [0.05, 0.05, 0.02]))
        estimate = estimate * z
        g.add_pose(i, estimate)
        g.add_factor(fullslam.Factor.between_pose2(i - 1, i, z, info))
    for i, j in [(0, 39), (5, 35), (10, 30)]:
        g.add_factor(fullslam.Factor.between_pose2(i, j, truth[i].between(truth[j]), info,
                                                   role="loop_closure"))
    false_loop = g.add_factor(fullslam.Factor.between_pose2(
        2, 20, fullslam.Pose2(1, 0, 0), info, role="loop_closure"))
    return g, false_loop


def test_keyword_options_have_the_cpp_names_and_defaults():
    o = fullslam.OptimizerOptions()
    assert (o.minimizer, o.linear_solver, o.outliers) == ("gn", "auto", "none")
    assert o.max_iterations == 100 and o.num_threads == 1
    assert o.function_tolerance == 1e-6 and o.parameter_tolerance == 1e-14
    assert o.gnc_starts == 2 and o.gnc_schedule.mu_factor == 1.4
    opt = fullslam.Optimizer(max_iterations=5, outliers="gnc", minimizer="lm")
    assert opt.options.max_iterations == 5 and opt.options.outliers == "gnc"
    with pytest.raises(TypeError, match="max_iteration"):
        fullslam.Optimizer(max_iteration=5)
    with pytest.raises(fullslam.InvalidArgumentError, match="gnc.*gn|expected one of"):
        fullslam.Optimizer(outliers="gncc")
    with pytest.raises(fullslam.InvalidArgumentError, match="num_threads.*must be >= 1"):
        fullslam.Optimizer(num_threads=0)
    base = fullslam.OptimizerOptions(max_iterations=7)
    assert fullslam.Optimizer(base, num_threads=2).options.max_iterations == 7
    assert "max_iterations=7" in repr(base)


def test_optimize_solves_and_reports(test_data):
    g = fullslam.read_graph(str(test_data / "loop2d.g2o"))
    before = g.total_chi2()
    s = fullslam.Optimizer().optimize(g)
    assert isinstance(s, fullslam.Summary) and s.ok and s.termination == "converged"
    assert s.initial_chi2 == pytest.approx(before)
    assert s.final_chi2 < 1e-9 and s.final_chi2 == pytest.approx(g.total_chi2(), abs=1e-12)
    assert s.gauge == [0] and s.iterations >= 1
    assert s.to_dict()["final_chi2"] == s.final_chi2
    assert "converged" in repr(s)


def test_outlier_method_rejects_the_false_loop():
    g, false_loop = loop_with_false_closure()
    s = fullslam.Optimizer(outliers="gnc").optimize(g)
    verdicts = {c.factor: c.inlier for c in s.loop_closures}
    assert verdicts[false_loop] is False and sum(verdicts.values()) == 3
    assert s.num_outliers == 1 and s.outlier_method == "gnc"
    plain = loop_with_false_closure()[0]
    assert fullslam.Optimizer().optimize(plain).final_chi2 > 10 * s.final_inlier_chi2


def test_failures_are_exceptions_with_the_summary():
    g = fullslam.Graph()
    g.add_pose(0, fullslam.Pose2())
    g.add_factor(fullslam.Factor.between_pose2(0, 1, fullslam.Pose2(), np.eye(3)))
    with pytest.raises(fullslam.InvalidGraphError) as error:
        fullslam.Optimizer().optimize(g)
    assert error.value.summary.termination == "invalid graph"
    uninitialised = fullslam.read_graph_string("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    assert issubclass(fullslam.SolverError, fullslam.Error)
    assert issubclass(fullslam.CancelledError, fullslam.Error)
    with pytest.raises(fullslam.InvalidGraphError, match="no estimate"):
        fullslam.Optimizer().optimize(uninitialised)
    report = fullslam.initialize(uninitialised)
    assert isinstance(report, fullslam.InitReport) and report.chosen == "spanning-tree"
    assert fullslam.Optimizer().optimize(uninitialised).ok


def test_callback_sees_iterations_and_can_stop():
    g, _ = loop_with_false_closure()
    seen = []
    s = fullslam.Optimizer(callback=lambda it: seen.append(it.iteration)).optimize(g)
    assert s.ok and seen and seen == sorted(seen)
    g, _ = loop_with_false_closure()
    before = g.array("Pose2")
    s = fullslam.Optimizer(callback=lambda it: False).optimize(g)
    assert s.termination == "user abort"
    np.testing.assert_array_equal(g.array("Pose2"), before)  # Unchanged on a stop.


def test_callback_exception_propagates_and_leaves_the_graph():
    g, _ = loop_with_false_closure()
    before = g.array("Pose2")

    def boom(it):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        fullslam.Optimizer(callback=boom).optimize(g)
    np.testing.assert_array_equal(g.array("Pose2"), before)


def big_grid_script(body):
    """A script building a 2D grid pose graph of 60x60 poses, then `body`."""
    return textwrap.dedent("""
        import sys, time, numpy as np, fullslam
        g = fullslam.Graph()
        n = 60
        info = np.eye(3) * 100
        rng = np.random.default_rng(1)
        for i in range(n * n):
            g.add_pose(i, fullslam.Pose2(*(rng.normal(0, 3, 3))))
        for r in range(n):
            for c in range(n):
                i = r * n + c
                if c + 1 < n:
                    g.add_factor(fullslam.Factor.between_pose2(i, i + 1, fullslam.Pose2(1, 0, 0), info))
                if r + 1 < n:
                    g.add_factor(fullslam.Factor.between_pose2(i, i + n, fullslam.Pose2(0, 1, 0), info))
    """) + textwrap.dedent(body)


def test_solve_releases_the_gil():
    script = big_grid_script("""
        import threading
        ticks = []
        stop = threading.Event()
        def tick():
            while not stop.is_set():
                ticks.append(time.perf_counter()); time.sleep(0.001)
        t = threading.Thread(target=tick); t.start()
        time.sleep(0.01)
        start = len(ticks)
        s = fullslam.Optimizer(minimizer="lm", max_iterations=30).optimize(g)
        during = len(ticks) - start
        stop.set(); t.join()
        print(during, s.time_s)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    during, solve_s = int(out[0]), float(out[1])
    assert solve_s > 0.05, "the solve was too short to tell"
    # Another Python thread ran through the solve: well over one tick per 10 ms.
    assert during > 0.1 * solve_s * 1000 / 10


def test_ctrl_c_interrupts_a_solve():
    script = big_grid_script("""
        before = g.array("Pose2")
        print("solving", flush=True)
        try:
            fullslam.Optimizer(minimizer="lm", max_iterations=100000, function_tolerance=0,
                               gradient_tolerance=0, parameter_tolerance=0).optimize(g)
            print("finished")
        except KeyboardInterrupt:
            print("interrupted", np.array_equal(before, g.array("Pose2")))
    """)
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "solving"
    time.sleep(0.5)  # Well inside the solve (uninterrupted: 140 iterations, about 6 s).
    start = time.perf_counter()
    child.send_signal(signal.SIGINT)
    out, _ = child.communicate(timeout=30)
    assert out.strip() == "interrupted True"
    assert time.perf_counter() - start < 5
