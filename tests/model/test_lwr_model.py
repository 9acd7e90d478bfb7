"""Tests of the KUKA LWR 4+ model, models/lwr4plus.urdf (see models/README.md)."""

import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex, RevoluteJoint

JOINTS = [f"lwr_joint_{i}" for i in range(1, 8)]
ARM_LINKS = ["lwr_base_link"] + [f"lwr_link_{i}" for i in range(1, 8)]

# Published limits (CentroEPiaggio/kuka-lwr), in degrees, deg/s and N.m.
#            +-position  velocity  effort
LIMITS_DEG = {
    "lwr_joint_1": (170.0, 110.0, 176.0),
    "lwr_joint_2": (120.0, 110.0, 176.0),
    "lwr_joint_3": (170.0, 128.0, 100.0),
    "lwr_joint_4": (120.0, 128.0, 100.0),
    "lwr_joint_5": (170.0, 204.0, 100.0),
    "lwr_joint_6": (120.0, 184.0, 38.0),
    "lwr_joint_7": (170.0, 184.0, 38.0),
}

# Axis signs of CentroEPiaggio/kuka-lwr (same in kuka-isir/rtt_lwr).
AXES = {
    "lwr_joint_1": (0, 0, 1),
    "lwr_joint_2": (0, -1, 0),
    "lwr_joint_3": (0, 0, 1),
    "lwr_joint_4": (0, 1, 0),
    "lwr_joint_5": (0, 0, 1),
    "lwr_joint_6": (0, -1, 0),
    "lwr_joint_7": (0, 0, 1),
}

# Chosen inertial set: CentroEPiaggio box approximations (kg, m).
MASSES = {
    "lwr_base_link": 2.0,
    "lwr_link_1": 2.35,
    "lwr_link_2": 2.35,
    "lwr_link_3": 2.35,
    "lwr_link_4": 2.35,
    "lwr_link_5": 2.35,
    "lwr_link_6": 1.10,
    "lwr_link_7": 0.25,
}
COMS = {
    "lwr_base_link": (0, 0, 0.055),
    "lwr_link_1": (0, -0.06, 0.13),
    "lwr_link_2": (0, 0.06, 0.07),
    "lwr_link_3": (0, 0.06, 0.13),
    "lwr_link_4": (0, -0.06, 0.07),
    "lwr_link_5": (0, 0, 0.124),
    "lwr_link_6": (0, 0, 0.0625),
    "lwr_link_7": (0, 0, 0),
}
# Box dimensions (x, y, z) in m; links 1-5 with the long side along z (the
# segment), see the README's correction note. Base: cylinder r 0.06, h 0.11.
BOXES = {
    "lwr_link_1": (0.06, 0.12, 0.26),
    "lwr_link_2": (0.06, 0.12, 0.26),
    "lwr_link_3": (0.06, 0.12, 0.26),
    "lwr_link_4": (0.06, 0.12, 0.26),
    "lwr_link_5": (0.06, 0.12, 0.248),
    "lwr_link_6": (0.125, 0.125, 0.125),
    "lwr_link_7": (0.1, 0.1, 0.1),
}

# Segment lengths along +z at q = 0 (m).
BASE_TO_J2 = 0.11 + 0.2005
J2_TO_J4 = 0.40
J4_TO_J6 = 0.39
J6_TO_FLANGE = 0.078


def model_path() -> pathlib.Path:
    repo_root = pathlib.Path(__file__).resolve().parents[2]
    return repo_root / "models" / "lwr4plus.urdf"


def expected_inertia_about_com(link: str) -> np.ndarray:
    m = MASSES[link]
    if link == "lwr_base_link":
        r, h = 0.06, 0.11
        ixx = m * (3 * r**2 + h**2) / 12
        return np.diag([ixx, ixx, m * r**2 / 2])
    x, y, z = BOXES[link]
    return np.diag([m * (y**2 + z**2), m * (x**2 + z**2), m * (x**2 + y**2)]) / 12


def rot(axis, angle) -> np.ndarray:
    """Rodrigues rotation matrix (independent of Drake)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(model_path()))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("lwr_base_link"))
    plant.Finalize()
    return plant


def urdf_inertials() -> dict:
    """Raw <inertial> blocks of the URDF, read without Drake."""
    root = ET.parse(model_path()).getroot()
    out = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        assert origin is None or origin.get("rpy", "0 0 0").split() == ["0"] * 3
        com = np.array([float(v) for v in origin.get("xyz").split()])
        a = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        inertia = np.array(
            [
                [a["ixx"], a["ixy"], a["ixz"]],
                [a["ixy"], a["iyy"], a["iyz"]],
                [a["ixz"], a["iyz"], a["izz"]],
            ]
        )
        mass = float(inertial.find("mass").get("value"))
        out[link.get("name")] = (mass, com, inertia)
    return out


def test_loads_with_seven_revolute_joints(plant):
    assert plant.num_positions() == 7
    assert plant.num_velocities() == 7
    for name in JOINTS:
        joint = plant.GetJointByName(name)
        assert isinstance(joint, RevoluteJoint), name
        np.testing.assert_array_equal(joint.revolute_axis(), AXES[name], err_msg=name)
    assert plant.GetJointByName("lwr_flange_joint").type_name() == "weld"
    assert plant.GetJointByName("lwr_flange_joint").parent_body().name() == "lwr_link_7"


def test_joint_limits(plant):
    for name, (pos_deg, vel_deg, _effort) in LIMITS_DEG.items():
        joint = plant.GetJointByName(name)
        pos, vel = np.deg2rad(pos_deg), np.deg2rad(vel_deg)
        np.testing.assert_allclose(joint.position_lower_limits(), [-pos], rtol=1e-12)
        np.testing.assert_allclose(joint.position_upper_limits(), [pos], rtol=1e-12)
        np.testing.assert_allclose(joint.velocity_lower_limits(), [-vel], rtol=1e-12)
        np.testing.assert_allclose(joint.velocity_upper_limits(), [vel], rtol=1e-12)
        assert joint.default_damping() == 0.0, name


def test_seven_actuators_with_effort_limits(plant):
    assert plant.num_actuators() == 7
    actuated = {}
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        actuated[actuator.joint().name()] = actuator.effort_limit()
    assert set(actuated) == set(JOINTS)
    for name, (_, _, effort) in LIMITS_DEG.items():
        assert actuated[name] == pytest.approx(effort, rel=1e-12), name
    # Actuation vector order is joint order 1..7.
    B = plant.MakeActuationMatrix()
    np.testing.assert_array_equal(B, np.eye(7))


def test_link_masses(plant):
    for link, mass in MASSES.items():
        assert plant.GetBodyByName(link).default_mass() == pytest.approx(mass), link
    assert plant.GetBodyByName("lwr_flange").default_mass() == 0.0


def test_total_mass(plant):
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context) == pytest.approx(15.1, abs=1e-9)
    assert sum(MASSES.values()) == pytest.approx(15.1, abs=1e-9)


def test_segment_lengths_at_zero(plant):
    context = plant.CreateDefaultContext()
    world = plant.world_frame()

    def p_world(frame):
        return plant.CalcRelativeTransform(context, world, frame).translation()

    expected = {
        "lwr_joint_2": BASE_TO_J2,
        "lwr_joint_4": BASE_TO_J2 + J2_TO_J4,
        "lwr_joint_6": BASE_TO_J2 + J2_TO_J4 + J4_TO_J6,
    }
    for name, z in expected.items():
        joint = plant.GetJointByName(name)
        for frame in (joint.frame_on_parent(), joint.frame_on_child()):
            np.testing.assert_allclose(
                p_world(frame), [0, 0, z], atol=1e-9, err_msg=name
            )
    base = plant.GetFrameByName("lwr_base_link")
    np.testing.assert_allclose(p_world(base), [0, 0, 0], atol=1e-12)
    X_WF = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("lwr_flange"))
    np.testing.assert_allclose(X_WF.translation(), [0, 0, 1.1785], atol=1e-9)
    np.testing.assert_allclose(X_WF.rotation().matrix(), np.eye(3), atol=1e-12)


def test_flange_with_q2_at_90_deg(plant):
    context = plant.CreateDefaultContext()
    q = np.zeros(7)
    q[1] = np.pi / 2
    plant.SetPositions(context, q)
    p_W_J2 = np.array([0.0, 0.0, BASE_TO_J2])
    arm = J2_TO_J4 + J4_TO_J6 + J6_TO_FLANGE
    R = rot(AXES["lwr_joint_2"], np.pi / 2)  # -y axis: +z maps to -x.
    expected = p_W_J2 + R @ np.array([0.0, 0.0, arm])
    np.testing.assert_allclose(expected, [-arm, 0, BASE_TO_J2], atol=1e-12)

    X_WF = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("lwr_flange"))
    p_W_F = X_WF.translation()
    assert np.linalg.norm(p_W_F - p_W_J2) == pytest.approx(0.868, abs=1e-9)
    assert p_W_F[2] == pytest.approx(BASE_TO_J2, abs=1e-9)
    np.testing.assert_allclose(p_W_F, expected, atol=1e-9)
    np.testing.assert_allclose(X_WF.rotation().matrix(), R, atol=1e-9)


def test_spatial_inertias_physically_valid(plant):
    for link in ARM_LINKS:
        M = plant.GetBodyByName(link).default_spatial_inertia()
        assert M.IsPhysicallyValid(), link
        assert M.get_mass() > 0, link


def test_inertia_values_match_chosen_set(plant):
    raw = urdf_inertials()
    assert set(raw) == set(ARM_LINKS)
    for link in ARM_LINKS:
        mass, com, inertia = raw[link]
        assert mass == pytest.approx(MASSES[link]), link
        np.testing.assert_allclose(com, COMS[link], atol=1e-12, err_msg=link)
        np.testing.assert_allclose(
            inertia, expected_inertia_about_com(link), rtol=1e-9, err_msg=link
        )
        # Drake read the same numbers (about the COM, in the link frame); it
        # would silently substitute a tensor that fails its validity test.
        M = plant.GetBodyByName(link).default_spatial_inertia()
        np.testing.assert_allclose(M.get_com(), com, atol=1e-12, err_msg=link)
        I_com = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(I_com, inertia, rtol=1e-9, atol=1e-15, err_msg=link)


def test_rotational_inertia_about_com_valid_numpy():
    """Independent of Drake: symmetric, positive definite, triangle inequality."""
    for link, (_, _, inertia) in urdf_inertials().items():
        np.testing.assert_array_equal(inertia, inertia.T, err_msg=link)
        eig = np.linalg.eigvalsh(inertia)
        assert np.all(eig > 0), (link, eig)
        for i in range(3):
            assert eig[i] <= eig[(i + 1) % 3] + eig[(i + 2) % 3], (link, eig)
