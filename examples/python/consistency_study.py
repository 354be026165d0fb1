#!/usr/bin/env python3
"""A small consistency study: Monte Carlo runs of the online estimator
(EKF front end + graph, known associations) on simulated worlds, the newest
pose's NEES at every graph solve — by the graph's marginal and by the EKF's
covariance — averaged over the runs and compared with the two-sided 95%
chi-square bounds. Plots both averages with the bounds to a PNG.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/consistency_study.py --out DIR
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import fullslam  # noqa: E402


def one_run(seed, steps, solve_every):
    """NEES series (graph, EKF) of the newest pose at each solve of one run."""
    log = fullslam.Simulator(world="uniform", steps=steps, seed=seed).run()
    truth = {r.time_s: r.pose for r in log.records if isinstance(r, fullslam.TruthRecord)}
    options = fullslam.OnlineSlamOptions(solve_every=solve_every, marginals=True)
    options.frontend.association = "known"
    slam = fullslam.OnlineSlam(log, options)
    slam.run(log)
    graph_nees, ekf_nees = [], []
    # The same front end again, alone: OnlineSlam's runs untouched by the graph.
    frontend = fullslam.EkfFrontEnd(log, options.frontend)
    frontend.run(log)
    ekf_by_time = {p.time_s: p for p in frontend.trajectory}
    for solve in slam.solves[:-1]:  # Periodic solves (the last one is the final solve).
        t = solve.log_time_s
        if t not in truth or t not in ekf_by_time or solve.newest_covariance is None:
            continue
        graph_nees.append(fullslam.pose2_nees(solve.newest_estimate, truth[t],
                                              solve.newest_covariance))
        e = ekf_by_time[t]
        ekf_nees.append(fullslam.pose2_nees(e.pose, truth[t], e.covariance))
    return graph_nees, ekf_nees


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    graph_series, ekf_series = [], []
    for r in range(args.runs):
        graph_nees, ekf_nees = one_run(seed=100 + r, steps=args.steps, solve_every=20)
        graph_series.append(graph_nees)
        ekf_series.append(ekf_nees)
    graph = fullslam.summarize_monte_carlo(graph_series, dof=3)
    ekf = fullslam.summarize_monte_carlo(ekf_series, dof=3)
    print(f"{args.runs} runs, 95% bounds of the average pose NEES [{graph.lower:.2f}, "
          f"{graph.upper:.2f}]")
    print(f"graph: average {graph.overall_average:.2f}, {100 * graph.fraction_inside:.0f}% of "
          f"the steps inside")
    print(f"  EKF: average {ekf.overall_average:.2f}, {100 * ekf.fraction_inside:.0f}% of the "
          f"steps inside")

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(graph.average, "o-", color="tab:blue", label="graph (marginal)")
    ax.plot(ekf.average, "s-", color="tab:orange", label="EKF")
    ax.axhline(graph.lower, color="0.5", ls="--", label="95% bounds")
    ax.axhline(graph.upper, color="0.5", ls="--")
    ax.set_xlabel("solve")
    ax.set_ylabel(f"average pose NEES over {args.runs} runs (3 dof)")
    ax.legend(loc="best")
    fig.savefig(out / "nees.png", dpi=120)
    print(f"wrote {out / 'nees.png'}")
    # A sanity check, not a consistency verdict: every run sampled, averages of the
    # order of the 3 degrees of freedom (a broken covariance is off by orders).
    sampled = all(graph_series) and all(ekf_series)
    plausible = all(graph.lower / 3 < s.overall_average < 3 * graph.upper for s in (graph, ekf))
    return 0 if sampled and plausible else 1


if __name__ == "__main__":
    raise SystemExit(main())
