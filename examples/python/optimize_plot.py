#!/usr/bin/env python3
"""Offline optimisation with a plot: read a graph, initialise and solve it as
`fullslam optimize` does, plot the trajectory before and after (matplotlib,
Agg backend: a PNG file, no display needed).

    PYTHONPATH=build/python /usr/bin/python3 examples/python/optimize_plot.py \
        [--graph data/sim_manhattan.g2o] --out build/examples/python/optimize_plot
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import fullslam  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", default=str(ROOT / "data" / "sim_manhattan.g2o"))
    parser.add_argument("--out", required=True, help="output directory")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    graph = fullslam.read_graph(args.graph)
    init = fullslam.initialize(graph)
    before = graph.array("Pose2")
    summary = fullslam.Optimizer(max_iterations=100).optimize(graph)
    after = graph.array("Pose2")
    print(init.brief_report())
    print(summary.brief_report())

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(before[:, 0], before[:, 1], color="0.6", lw=0.8, label="initial guess")
    ax.plot(after[:, 0], after[:, 1], color="tab:blue", lw=1.2, label="optimised")
    if graph.num_landmarks:
        points = graph.array("Point2")
        ax.scatter(points[:, 0], points[:, 1], s=4, color="tab:red", label="landmarks")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"chi2 {summary.initial_chi2:.6g} -> {summary.final_chi2:.6g}")
    ax.legend(loc="best")
    fig.savefig(out / "trajectory.png", dpi=120)
    fullslam.write_graph(graph, str(out / "optimized.g2o"))
    print(f"wrote {out / 'trajectory.png'} and {out / 'optimized.g2o'}")
    return 0 if summary.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
