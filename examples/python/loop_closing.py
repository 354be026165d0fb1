#!/usr/bin/env python3
"""A loop-closing pipeline with a false loop: a simulated robot drives 2.5
laps, its odometry goes into a Mapper pose by pose (solved every 100 poses),
a loop closure comes in every 25 poses once it revisits a place (the pose of
the earlier visit nearest to it, measured from the truth with noise), and one
false recognition joins two places 30 m apart. Least squares bends the map onto the
false loop; GNC rejects it. Exits 1 unless GNC rejects exactly the false loop.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/loop_closing.py --out DIR
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fullslam  # noqa: E402


def run(outliers, log, truth):
    """The pipeline with one outlier method; returns the mapper, its summary, the false loop."""
    mapper = fullslam.Mapper(outliers=outliers, solve_every=100)
    odometry = [r for r in log.records if isinstance(r, fullslam.OdometryRecord)]
    positions = np.array([p.translation for p in truth])
    mapper.add_pose(0, log.start or fullslam.Pose2())
    loop_info = np.diag([100.0, 100.0, 400.0])
    rng = np.random.default_rng(7)
    false_loop = None
    for i, record in enumerate(odometry, start=1):
        mapper.add_odometry(i - 1, i, record.increment, np.linalg.inv(record.covariance))
        if i % 25 == 0 and i > 300:
            earlier = np.linalg.norm(positions[: i - 300] - positions[i], axis=1)
            j = int(np.argmin(earlier))
            if earlier[j] < 1.5:  # A revisit: place recognition fires.
                z = truth[j].between(truth[i]).plus(rng.normal(0, [0.05, 0.05, 0.02]))
                mapper.add_loop_closure(j, i, z, loop_info)
        if i == 900:  # A false recognition: a place 30 m away taken for this one.
            far = int(np.argmin(np.abs(np.linalg.norm(positions[:600] - positions[i], axis=1) - 30)))
            false_loop = mapper.add_loop_closure(far, i, fullslam.Pose2(), loop_info)
    return mapper, mapper.solve(), false_loop


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    log = fullslam.Simulator(world="uniform", route="loop", steps=1400, seed=5).run()
    truth = [r.pose for r in log.records if isinstance(r, fullslam.TruthRecord)]
    truth_rows = log.truth_array()
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(truth_rows[:, 1], truth_rows[:, 2], color="0.6", lw=2, label="truth")
    verdicts = {}
    for method, color in (("none", "tab:red"), ("gnc", "tab:blue")):
        mapper, summary, false_loop = run(method, log, truth)
        poses = mapper.graph.array("Pose2")
        estimate = np.column_stack([truth_rows[: len(poses), 0], poses])
        ate = fullslam.absolute_trajectory_error(estimate, truth_rows).rmse
        rejected = [c.factor for c in summary.loop_closures if not c.inlier]
        verdicts[method] = (rejected, false_loop)
        print(f"{method:>4}: {len(summary.loop_closures)} loop closures, rejected {rejected} "
              f"(the false one is {false_loop}); ATE {ate:.3f} m; {summary.brief_report()[:60]}")
        ax.plot(poses[:, 0], poses[:, 1], color=color, lw=1, label=f"outliers={method}")
    ax.set_aspect("equal")
    ax.legend(loc="best")
    fig.savefig(out / "loop_closing.png", dpi=120)
    print(f"wrote {out / 'loop_closing.png'}")
    rejected, false_loop = verdicts["gnc"]
    return 0 if rejected == [false_loop] else 1


if __name__ == "__main__":
    raise SystemExit(main())
