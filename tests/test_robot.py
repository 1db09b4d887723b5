import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from helpers import rpr_config

from rac.errors import (
    RobotFileNotFoundError,
    RobotLoadError,
    UnknownFrameError,
    UnknownRobotError,
    UnsupportedModelError,
)
from rac.robot import builtin_urdf, load_robot
from rac.robot.rpr import THETA_PAPER, paper_inertia, paper_kinematics, theta_from_masses


def test_rpr_structure(rpr):
    assert rpr.joint_names == ["phi1", "r1", "phi2"]
    assert rpr.nq == 3
    assert rpr.lower_limits[1] == 0.0 and rpr.upper_limits[1] == 1.0
    assert abs(sum(rpr.model.inertias[i].mass for i in range(1, 4)) - 5.8) < 1e-12


def test_crba_equals_paper_inertia(rpr, rng):
    """ERRATA item 2: with cos/sin of φ2, D equals Pinocchio's CRBA to machine precision."""
    for _ in range(20):
        q = rpr_config(rng)
        np.testing.assert_allclose(rpr.mass_matrix(q), paper_inertia(q), atol=1e-12)


def test_printed_inertia_with_s12_c12_is_wrong(rpr):
    """The printed D (with S12/C12) does not match the URDF arm: the erratum is needed."""
    q = np.array([0.7, 0.3, -0.7])
    phi1, r1, phi2 = q
    t1, t2, t3, t4, t5 = THETA_PAPER
    c12 = np.cos(phi1 + phi2)
    printed_d22 = t1 * r1**2 - t4 * r1 + 2 * t2 * r1 * c12 + t3 + t5
    assert abs(printed_d22 - rpr.mass_matrix(q)[0, 0]) > 0.1


def test_theta_from_table1():
    np.testing.assert_allclose(theta_from_masses(), [5.8, 3.09, 1.836, 0.5, 0.5 / 3], rtol=1e-12)


def test_gravity_is_normal_to_plane(rpr, rng):
    for _ in range(5):
        np.testing.assert_allclose(rpr.gravity(rpr_config(rng)), 0.0, atol=1e-12)


def test_forward_kinematics_matches_yourdfpy(rpr, rng):
    urdf = yourdfpy.URDF.load(str(builtin_urdf("rpr")), load_meshes=False)
    for _ in range(10):
        q = rpr_config(rng)
        urdf.update_cfg({n: q[i] for i, n in enumerate(rpr.joint_names)})
        pin.framesForwardKinematics(rpr.model, rpr.data, q)
        for frame in ("link1", "link2", "ee"):
            T = urdf.get_transform(frame, "base_link")
            M = rpr.data.oMf[rpr.frame_id(frame)]
            np.testing.assert_allclose(M.homogeneous, T, atol=1e-12)
        np.testing.assert_allclose(rpr.data.oMf[rpr.frame_id("ee")].translation[:2], paper_kinematics(q), atol=1e-12)


def test_panda_forward_kinematics_matches_yourdfpy(panda, rng):
    urdf = yourdfpy.URDF.load(str(panda.urdf_path), load_meshes=False, build_collision_scene_graph=False)
    for _ in range(3):
        q = panda.random_configuration(rng)
        cfg = {n: q[i] for i, n in enumerate(panda.joint_names)}
        cfg.update({"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
        urdf.update_cfg(cfg)
        pin.framesForwardKinematics(panda.model, panda.data, q)
        T = urdf.get_transform("panda_link8", urdf.base_link)
        np.testing.assert_allclose(panda.data.oMf[panda.frame_id("panda_link8")].homogeneous, T, atol=1e-9)


def test_locked_joints(panda):
    assert panda.nq == 7
    assert "panda_finger_joint1" not in panda.joint_names


def test_missing_file(tmp_path):
    with pytest.raises(RobotFileNotFoundError, match="not found"):
        load_robot(tmp_path / "nope.urdf")


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(RobotLoadError, match="not a valid URDF"):
        load_robot(bad)


def test_unknown_robot_name():
    with pytest.raises(UnknownRobotError, match="pandaa"):
        load_robot("pandaa")


def test_unknown_frame(rpr):
    with pytest.raises(UnknownFrameError, match="did you mean ee"):
        rpr.frame_id("eee")


def test_unknown_locked_joint():
    with pytest.raises(UnknownFrameError, match="no joint"):
        load_robot("rpr", locked_joints=["elbow"])


CONTINUOUS = """<robot name="c"><link name="a"/><link name="b"><inertial><mass value="1"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
    <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>"""


def test_continuous_joint_is_loaded_as_an_unbounded_angle(tmp_path):
    f = tmp_path / "cont.urdf"
    f.write_text(CONTINUOUS)
    r = load_robot(f)
    assert r.nq == 1 and r.unbounded_joints == ("j",)
    assert r.lower_limits[0] == -np.inf and r.upper_limits[0] == np.inf
    with pytest.raises(UnsupportedModelError, match="nq = 2 != nv = 1"):
        load_robot(f, continuous_as_revolute=False)


def test_kinova_continuous_joints(rng):
    """Kinova's URDF has three continuous joints: loaded as angles, same kinematics as yourdfpy's."""
    kinova = load_robot("kinova")
    assert kinova.nq == 6 and len(kinova.unbounded_joints) == 3
    urdf = yourdfpy.URDF.load(str(kinova.urdf_path), load_meshes=False, build_collision_scene_graph=False)
    for _ in range(3):
        q = kinova.random_configuration(rng)
        urdf.update_cfg({n: q[i] for i, n in enumerate(kinova.joint_names)})
        pin.framesForwardKinematics(kinova.model, kinova.data, q)
        T = urdf.get_transform("j2s6s200_end_effector", urdf.base_link)
        np.testing.assert_allclose(kinova.data.oMf[kinova.frame_id("j2s6s200_end_effector")].homogeneous, T,
                                   atol=1e-9)


def test_geometry_for_viewers():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = load_robot("rpr", with_geometry=True)
    assert [g.name for g in r.visual_model.geometryObjects] == ["base_link_0", "rotor_0", "link1_0", "link2_0",
                                                                "load_0"]
    p = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"], with_geometry=True)
    assert p.nq == 7 and p.visual_model.ngeoms > 7
    assert max(g.parentJoint for g in p.visual_model.geometryObjects) <= p.model.njoints - 1


def test_one_registry_holds_every_robot_default():
    """Frames, q0 and locked joints come from rac.robot.registry alone: the arm experiments, the
    benchmark and the viewer read the same entries (the UR5 q0 once differed between two copies)."""
    from rac.experiments import arm, bench
    from rac.robot.registry import KNOWN_ROBOTS, arm_defaults, known_robot
    from rac.viz.meshcat_viewer import default_frame

    assert arm.KNOWN_ARMS == arm_defaults() and set(arm.KNOWN_ARMS) == {"rpr", "panda", "ur5", "kinova"}
    assert tuple(bench.UR5_Q0) == KNOWN_ROBOTS["ur5"].q0 and tuple(bench.PANDA_Q0) == KNOWN_ROBOTS["panda"].q0
    assert known_robot("no-such-robot") is None
    for name in ("rpr", "panda", "ur5"):
        entry = known_robot(name)
        robot = load_robot(name, locked_joints=list(entry.locked_joints))
        assert default_frame(robot) == entry.frame
        if entry.q0 is not None:
            assert len(entry.q0) == robot.nq
