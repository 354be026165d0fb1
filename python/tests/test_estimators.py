"""Simulator, SimulatorOptions, SensorLog and its records, EkfSlam,
EkfFrontEnd (+ options), OnlineSlam (+ options, SolveRecord)."""

import numpy as np
import pytest

import fullslam


def small_log(steps=120, seed=3):
    return fullslam.Simulator(steps=steps, seed=seed, world="uniform").run()


def test_simulator_is_fixed_by_its_seed_and_checks_options():
    a, b = small_log(), small_log()
    assert a.num_scans == 121 and a.num_motions == 120 and len(a.landmarks) == 100
    def odometry(log):
        return [r.increment.to_vector().tolist() for r in log.records
                if isinstance(r, fullslam.OdometryRecord)]

    np.testing.assert_array_equal(a.truth_array(), b.truth_array())
    assert odometry(a) == odometry(b) and odometry(a) != odometry(small_log(seed=4))
    kinds = {type(r).__name__ for r in a.records}
    assert {"OdometryRecord", "ScanRecord", "TruthRecord"} <= kinds
    with pytest.raises(fullslam.InvalidArgumentError, match="steps"):
        fullslam.Simulator(steps=-1)
    with pytest.raises(fullslam.InvalidArgumentError, match="world"):
        fullslam.Simulator(world="mars")
    with pytest.raises(TypeError):
        fullslam.Simulator(stepz=3)
    assert fullslam.SimulatorOptions(route="figure8").route == "figure8"


def test_sensor_log_roundtrip(tmp_path):
    log = small_log(steps=20)
    path = str(tmp_path / "run.log")
    fullslam.write_sensor_log(log, path)
    again = fullslam.read_sensor_log(path)
    assert again.num_observations == log.num_observations
    np.testing.assert_array_equal(again.truth_array(), log.truth_array())
    built = fullslam.SensorLog()
    built.records = [fullslam.OdometryRecord(time_s=1.0, increment=fullslam.Pose2(1, 0, 0),
                                             covariance=np.eye(3) * 1e-4),
                     fullslam.ScanRecord(time_s=1.0, var_range=0.01, var_bearing=1e-4,
                                         observations=[fullslam.Observation(range=2.0, true_id=0)])]
    built.validate()
    bad = fullslam.SensorLog()
    bad.records = [fullslam.ScanRecord(time_s=0.0, var_range=-1.0, var_bearing=1e-4)]
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.write_sensor_log(bad, str(tmp_path / "bad.log"))
    with pytest.raises(fullslam.IoError):
        fullslam.read_sensor_log(str(tmp_path / "missing.log"))


def test_ekf_slam_predict_update_and_checks():
    ekf = fullslam.EkfSlam(fullslam.Pose2(), np.eye(3) * 1e-6)
    R = np.diag([0.01, 1e-4])
    i = ekf.add_landmark([5.0, 0.0], R)
    assert i == 0 and ekf.num_landmarks == 1
    np.testing.assert_allclose(ekf.landmark(0), [5, 0], atol=1e-12)
    ekf.predict_odometry(fullslam.Pose2(1, 0, 0), np.diag([1e-3, 1e-3, 1e-4]))
    before = np.trace(ekf.pose_covariance)
    ekf.begin_scan()
    innovation = ekf.update(0, [4.0, 0.0], R)
    assert innovation.mahalanobis2 >= 0 and innovation.S.shape == (2, 2)
    assert np.trace(ekf.pose_covariance) < before
    assert ekf.state.shape == (5,) and ekf.covariance.shape == (5, 5) and ekf.is_finite()
    with pytest.raises(IndexError):
        ekf.update(3, [4.0, 0.0], R)
    with pytest.raises(fullslam.InvalidArgumentError):
        ekf.update(0, [4.0, 0.0], -R)
    ekf.remove_landmark(0)
    assert ekf.num_landmarks == 0


def test_ekf_front_end_on_a_simulated_log():
    log = small_log()
    fe = fullslam.EkfFrontEnd(log, association="known")
    fe.run(log)
    traj = fe.trajectory_array()
    assert traj.shape == (121, 4) and fe.num_confirmed > 10
    ate = fullslam.absolute_trajectory_error(traj, log.truth_array())
    assert ate.rmse < 1.0
    options = fullslam.EkfFrontEndOptions(association="jcbb", confirm_sightings=2)
    assert options.association == "jcbb" and options.fej is True
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.EkfFrontEndOptions(association="psychic")


def test_online_slam_solves_and_gives_marginals():
    log = small_log()
    options = fullslam.OnlineSlamOptions(solve_every=40, marginals=True)
    options.frontend.association = "known"
    slam = fullslam.OnlineSlam(log, options, solver=fullslam.OptimizerOptions(max_iterations=20))
    slam.run(log)
    assert len(slam.solves) >= 3
    last = slam.solves[-1]
    assert isinstance(last, fullslam.SolveRecord) and last.summary.ok
    assert last.newest_covariance.shape == (3, 3)
    graph_traj = slam.graph_trajectory()
    assert graph_traj.shape[1] == 4 and len(slam.graph_landmarks()) > 10
    graph_ate = fullslam.absolute_trajectory_error(graph_traj, log.truth_array()).rmse
    dead_ate = fullslam.absolute_trajectory_error(slam.dead_reckoning(), log.truth_array()).rmse
    assert graph_ate < dead_ate
    np.testing.assert_allclose(slam.marginal(last.newest_pose), last.newest_covariance, rtol=1e-9)
    assert slam.graph.num_poses == graph_traj.shape[0]


def test_online_slam_takes_the_back_end_association_options():
    options = fullslam.OnlineSlamOptions()
    r = options.reassociation
    assert r.enabled is False and r.split.enabled is False and r.islands.enabled is False
    assert r.split.min_separation_sigma == pytest.approx(2.0) and r.gating_radius == 3.0
    r = fullslam.ReassociationOptions(enabled=True, gating_radius=2.5)
    r.split = fullslam.ReassociationSplit(enabled=True, min_pairs=4)
    r.islands = fullslam.ReassociationIslands(enabled=True)
    options.reassociation = r
    options.reassociation.visibility = fullslam.ReassociationVisibility(enabled=True, max_range=20.0)
    assert options.reassociation.split.min_pairs == 4 and options.reassociation.islands.enabled
    assert options.reassociation.visibility.max_range == 20.0
    assert options.reassociation.gating_radius == 2.5
    options.merge.enabled = True
    options.frontend.association = "jcbb"
    log = small_log()
    slam = fullslam.OnlineSlam(log, options)
    slam.run(log)
    rows = slam.graph_assignments()
    graph = fullslam.score_association([(t, l) for _, _, t, l in rows])
    fe = fullslam.EkfFrontEnd(log, association="jcbb")
    fe.run(log)
    ekf = fullslam.score_association(fe.final_assignments())
    assert graph.precision >= ekf.precision - 1e-12 and graph.recall >= ekf.recall - 1e-12
    # A bad value is refused when the run starts, not silently used.
    bad = fullslam.OnlineSlamOptions()
    bad.reassociation.enabled = True
    bad.reassociation.split.enabled = True
    bad.reassociation.split.floor_sigma = 0.0
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.OnlineSlam(log, bad)


def test_association_decisions_are_scored_for_the_filter_and_the_graph():
    log = small_log()
    options = fullslam.OnlineSlamOptions(solve_every=40)
    options.frontend.association = "jcbb"
    slam = fullslam.OnlineSlam(log, options)
    slam.run(log)
    rows = slam.graph_assignments()
    observations = sum(len(r.observations) for r in log.records
                       if isinstance(r, fullslam.ScanRecord))
    assert len(rows) == observations
    scan, index, true_id, landmark = rows[0]
    assert (scan, index) == (0, 0) and true_id >= 0 and landmark is not None
    graph = fullslam.score_association([(t, l) for _, _, t, l in rows])
    assert isinstance(graph, fullslam.AssociationScore)
    assert 0.9 < graph.precision <= 1 and 0.5 < graph.recall <= 1
    assert graph.assigned <= graph.observations == observations
    # The same landmarks as the filter's map: its final decisions score alike.
    fe = fullslam.EkfFrontEnd(log, association="jcbb")
    fe.run(log)
    ekf = fullslam.score_association(fe.final_assignments())
    assert ekf.precision == pytest.approx(graph.precision)
    # One wrong decision lowers the precision; nothing with a true id scores None.
    worse = fullslam.score_association([(0, 1), (0, 1), (1, 1)])
    assert worse.precision == pytest.approx(2 / 3) and worse.landmarks == 1
    assert fullslam.score_association([(-2, 5)]) is None


def test_every_record_type_roundtrips_through_a_file(tmp_path):
    log = fullslam.SensorLog()
    log.name = "records"
    gates = fullslam.AssociationOptions(gate_probability=0.95)
    assert gates.gate_probability == 0.95 and gates.jcbb_node_budget == 200000
    assert not gates.mutual_exclusion
    assert fullslam.AssociationOptions(mutual_exclusion=True).mutual_exclusion
    log.records = [
        fullslam.VelocityRecord(time_s=0.5, v=1.0, omega=0.1, dt_s=0.5, var_v=0.01, var_omega=1e-4),
        fullslam.PositionRecord(time_s=0.6, position=[1.0, 2.0]),
        fullslam.TruthRecord(time_s=0.7, pose=fullslam.Pose2(0.5, 0, 0.05)),
        fullslam.LaserScanRecord(time_s=0.8, angle_min_rad=-0.1, angle_increment_rad=0.1,
                                 max_range=10.0, var_range=1e-4, ranges=[1.0, float("inf"), 2.0]),
    ]
    path = str(tmp_path / "records.log")
    fullslam.write_sensor_log(log, path)
    again = fullslam.read_sensor_log(path)
    kinds = [type(r) for r in again.records]
    assert kinds == [fullslam.VelocityRecord, fullslam.PositionRecord, fullslam.TruthRecord,
                     fullslam.LaserScanRecord]
    assert again.records[3].ranges[1] == float("inf") and again.records[0].omega == 0.1
    np.testing.assert_allclose(again.records[1].position, [1, 2])
    fe = fullslam.EkfFrontEnd(again)
    fe.run(again)
    first = fe.trajectory[0]
    assert isinstance(first, fullslam.PoseEstimate) and first.covariance.shape == (3, 3)


def test_front_end_landmarks_and_innovations():
    log = small_log(steps=30)
    fe = fullslam.EkfFrontEnd(log, association="known")
    fe.run(log)
    assert all(isinstance(l, fullslam.FrontEndLandmark) and l.confirmed for l in fe.landmarks)
    ekf = fe.ekf
    innovation = ekf.compute_innovation(0, [5.0, 0.1], np.diag([0.01, 1e-4]))
    assert isinstance(innovation, fullslam.Innovation) and innovation.nu.shape == (2,)
