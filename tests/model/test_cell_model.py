"""grinding.model.cell_model: the arm, tool and wall as plant models; the contact's tilt
stiffness."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Cylinder,
    HydroelasticContactRepresentation,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction

from grinding.config import LoadScenario
from grinding.model.cell_model import ContactTiltStiffness


def _ContactMomentPerTilt(scenario, tilt_rad: float, depth_m: float) -> float:
    """Drake's hydroelastic pressure's moment on the disc about its face centre, per radian of tilt.

    The scenario's wall (AddWall) and its disc (a free body with the tool's
    collision geometry), the face ``depth_m`` into the wall at its centre and
    turned by ``tilt_rad`` about the face's Px.
    """
    from pydrake.math import RollPitchYaw
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    from grinding.cell.process_force import SurfaceTriangles, TriangleElements
    from grinding.model.cell_model import AddWall

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.001,
                                                      contact_model="hydroelastic"), builder)
    X_WP = AddWall(plant, scenario, with_marker=False)
    disc = plant.AddRigidBody("disc", SpatialInertia.SolidCylinderWithMass(
        1.0, 0.0625, 0.01, [0, 0, 1]))
    t = scenario.tool
    props = ProximityProperties()
    AddContactMaterial(dissipation=0.0, point_stiffness=None,
                       friction=CoulombFriction(0.0, 0.0), properties=props)
    if t.disc_hydroelastic == "rigid":
        AddRigidHydroelasticProperties(0.004, props)
    else:
        AddCompliantHydroelasticProperties(0.004, t.disc_hydroelastic_modulus_Pa, props)
    # The face (Dz = +half thickness) toward the wall: the disc's z along -Pz.
    plant.RegisterCollisionGeometry(disc, RigidTransform([0, 0, -t.disc_thickness_m / 2]),
                                    Cylinder(t.disc_diameter_m / 2, t.disc_thickness_m),
                                    "disc", props)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    # Disc frame D: its face centre at the origin, z out of the face; R_PD
    # faces the wall (Dz = -Pz), then tilts about Px.
    R_PD = RotationMatrix(RollPitchYaw(math.pi + tilt_rad, 0.0, 0.0))
    X_PD = RigidTransform(R_PD, [0.0, 0.0, -depth_m])
    plant.SetFreeBodyPose(pc, disc, X_WP @ X_PD)
    surfaces = plant.get_geometry_query_input_port().Eval(pc).ComputeContactSurfaces(
        HydroelasticContactRepresentation.kPolygon)
    assert len(surfaces) == 1
    vertices, p = SurfaceTriangles(surfaces[0])
    area = TriangleElements(vertices, p)[0]
    # The pressure pushes the disc out of the wall (+Pz); its moment about the
    # face centre on Px comes from the integral of Py p over each triangle,
    # exact for a linear field: A / 12 (sum y_i p_i + sum y_i sum p_i).
    R_WP = X_WP.rotation().matrix()
    y = (vertices - (X_WP @ X_PD).translation()) @ R_WP[:, 1]
    moment = area / 12.0 * ((y * p).sum(axis=1) + y.sum(axis=1) * p.sum(axis=1))
    return abs(float(moment.sum())) / abs(tilt_rad)


@pytest.mark.parametrize("overrides", [
    ["wall.hydroelastic_modulus_Pa=1e5"], [],
    ["tool.disc_hydroelastic=compliant", "wall.hydroelastic=rigid"]])
def test_the_wall_tilt_stiffness_is_the_pressure_fields(overrides):
    """ContactTiltStiffness against Drake's hydroelastic pressure on a tilted disc.

    Shallow (0.3 mm, a 0.1 deg tilt), where the face alone carries the
    pressure; deeper into a compliant wall, the rim's side adds to it (the
    term is the face's).
    """
    s = LoadScenario(overrides=overrides)
    k_wall = ContactTiltStiffness(s)
    shallow = _ContactMomentPerTilt(s, math.radians(0.1), 0.0003)
    assert shallow == pytest.approx(k_wall, rel=0.03)
    if s.wall.hydroelastic == "compliant":
        assert _ContactMomentPerTilt(s, math.radians(0.1), 0.002) > shallow


def test_disc_wall_distance_is_the_face_height_less_the_near_rims_drop():
    from grinding.model.cell_model import DiscWallDistance

    n_W, p_WP = np.array([0.0, 0.0, 1.0]), np.zeros(3)
    p_disc = np.array([0.3, -0.1, 0.05])
    assert DiscWallDistance(p_disc, -n_W, 0.0625, p_WP, n_W) == pytest.approx(0.05)  # flat
    tilt = math.radians(10.0)
    axis = -np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    assert DiscWallDistance(p_disc, axis, 0.0625, p_WP, n_W) == pytest.approx(
        0.05 - 0.0625 * math.sin(tilt))


def test_the_wall_faces_the_robot_and_the_tool_faces_the_wall():
    from grinding.model.cell_model import DesiredToolOrientation, WallFacePose

    s = LoadScenario(overrides=["wall.yaw_deg=0", "wall.pitch_deg=0"])
    X_WP = WallFacePose(s.wall)
    np.testing.assert_allclose(X_WP.translation(), [s.wall.distance_m, s.wall.lateral_m,
                                                    s.wall.height_m])
    np.testing.assert_allclose(X_WP.rotation().matrix()[:, 2], [-1.0, 0.0, 0.0], atol=1e-12)
    R_WT = DesiredToolOrientation(s)
    np.testing.assert_allclose(R_WT[:, 2], [1.0, 0.0, 0.0], atol=1e-12)  # Tz = -Pz
    yawed = dataclasses.replace(s.wall, yaw_deg=90.0)  # beyond what a scenario may ask
    np.testing.assert_allclose(WallFacePose(yawed).rotation().matrix()[:, 2],
                               [0.0, -1.0, 0.0], atol=1e-12)


def test_average_offset_is_the_mean_then_exponential():
    from grinding.model.cell_model import AverageOffset

    values = [1.0, 2.0, 4.0, 5.0]
    c = 0.0
    for k, v in enumerate(values[:3]):
        c = AverageOffset(c, v, k, 4)
    assert c == pytest.approx(np.mean(values[:3]))
    c = AverageOffset(c, 5.0, 3, 4)
    assert c == pytest.approx(np.mean(values))
    assert AverageOffset(c, 7.0, 10, 4) == pytest.approx(c + (7.0 - c) / 4)
    assert AverageOffset(c, 7.0, 10, 1) == 7.0
