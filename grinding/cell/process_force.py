"""The grinding process's force on the disc, from the contact's pressure field, and its truth.

Model (the disc does not spin in the plant). A spinning abrasive disc pressed
on a wall is dragged by the wall against its own sliding velocity wherever
it presses: on each element e of the hydroelastic contact surface (area
A_e, pressure p_e, point x_e),

    f_e = -c p_e A_e v_e / |v_e|,   v_e = w z x (x_e - p_WT) + v_B(x_e),

projected on the wall plane, with c the scenario's
``tool.tangential_force_coefficient`` (tangential over normal force, the
grinding force ratio F_t / F_n: 0.2-0.5 for abrasive grinding of mineral
materials; Malkin & Guo, "Grinding Technology", 2nd ed., 2008, ch. 5, and
Tönshoff et al. 2002 for stone), w the spindle's speed about the tool axis z
(sign from ``tool.spindle_rpm``) and v_B the disc's own motion at x_e (a few
mm/s against the rim's tens of m/s). Summed over the patch:

- the net side force F_t = sum f_e: nearly zero for a flat disc pressed
  evenly (the drag on one half cancels the other's), and growing with the
  pressure's imbalance when the disc is tilted or off-centre;
- the spindle's reaction torque about the tool axis, about c N r_mean (2/3
  of the radius for a uniform pressure), part of tau = sum (x_e - p_WT) x f_e.

The wrench (F_t, tau) is applied to the tool body at the disc face centre
To, so the F/T sensor and joint 7 feel it. The elements are the contact
surface's polygons, fan-triangulated, each with its area, centroid and the
pressure field's mean over its vertices (exact for the field's linear
interpolation). A point contact (no pressure field) counts as one element.

``GrindingForce`` is that sum as a plain function (tested against closed
forms for a uniformly and a linearly pressed disc).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem, ValueProducer

from grinding.cell.faults import DisplacedWallForce
from grinding.control.vec3 import Cross
from grinding.framework.callback_times import StationBlock, Timed
from grinding.model.cell_model import DiscWallDistance

RPM_TO_RAD_PER_S = 2.0 * math.pi / 60.0


def _CrossRows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (k, 3) arrays (np.cross's overhead is larger)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    out = np.empty(a.shape)
    out[:, 0] = a1 * b2 - a2 * b1
    out[:, 1] = a2 * b0 - a0 * b2
    out[:, 2] = a0 * b1 - a1 * b0
    return out


def _SkewT(w) -> np.ndarray:
    """[w]x transposed, so that the rows of x @ _SkewT(w) are w x x's rows."""
    w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
    return np.array([[0.0, w2, -w1], [-w2, 0.0, w0], [w1, -w0, 0.0]])


def _SumOfCrosses(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_i a_i x b_i of (k, 3) arrays, from the antisymmetric part of a^T b."""
    m = a.T @ b
    return np.array([m[1, 2] - m[2, 1], m[2, 0] - m[0, 2], m[0, 1] - m[1, 0]])


def SlidingMotion(p_WT: np.ndarray, spin_W: np.ndarray, V_WB: np.ndarray | None = None,
                  p_WB: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A (3, 3), b (3,)): the disc's sliding velocity as a map of points, v(x) = x A + b.

    The spindle's rotation (``spin_W``, the angular velocity [rad/s] about
    the tool axis, about p_WT) plus the tool body's own motion (``V_WB`` =
    [w_WB, v_WBo], at the body origin ``p_WB``), if given, are both rigid
    motions, so v = Omega x x + b with Omega = w + w_WB and b = v_WBo -
    w x p_WT - w_WB x p_WB: for rows x, v = x A + b with A = [Omega]x^T.
    """
    omega = np.asarray(spin_W, float)
    b = -Cross(omega, p_WT)
    if V_WB is not None:
        w = np.asarray(V_WB[:3], float)
        b = b + np.asarray(V_WB[3:], float) - Cross(w, p_WB)
        omega = omega + w
    return _SkewT(omega), b


def SlidingVelocities(x_W: np.ndarray, p_WT: np.ndarray, spin_W: np.ndarray,
                      V_WB: np.ndarray | None = None, p_WB: np.ndarray | None = None
                      ) -> np.ndarray:
    """The disc's sliding velocity on the wall at the points x_W (k, 3) [m/s].

    v = w x (x - p_WT) + v_B(x): the spindle's rotation (``spin_W``, the
    angular velocity [rad/s] about the tool axis) plus the tool body's own
    motion (``V_WB`` = [w_WB, v_WBo], at the body origin ``p_WB``), if given
    (:func:`SlidingMotion`).
    """
    A, b = SlidingMotion(p_WT, spin_W, V_WB, p_WB)
    return np.atleast_2d(np.asarray(x_W, float)) @ A + b


def InPlaneSliding(x_W: np.ndarray, motion: tuple[np.ndarray, np.ndarray],
                   projector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v (k, 3), |v| (k,)): the sliding velocity's part in the wall plane at the points x_W.

    ``motion`` is :func:`SlidingMotion`'s (A, b) and ``projector`` the plane's
    I - n n^T: v = (x A + b)(I - n n^T), one product for all the points
    (``InPlane(SlidingVelocities(...), n)``, at once).
    """
    A, b = motion
    v = np.atleast_2d(np.asarray(x_W, float)) @ (A @ projector) + b @ projector
    return v, np.sqrt(np.einsum("ij,ij->i", v, v))


def PlaneProjector(n_W: np.ndarray) -> np.ndarray:
    """I - n n^T: a W vector's part in the plane of unit normal n_W."""
    n = np.asarray(n_W, float)
    return np.eye(3) - np.outer(n, n)


def InPlane(v_W: np.ndarray, n_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v (k, 3), |v| (k,)): velocities v_W's part in the plane of normal n_W, and its norm."""
    v = np.asarray(v_W, float)
    v = v - np.outer(v @ n_W, n_W)
    return v, np.sqrt(np.einsum("ij,ij->i", v, v))


def GrindingForce(normal_N: np.ndarray, x_W: np.ndarray, v_W: np.ndarray, n_W: np.ndarray,
                  p_WT: np.ndarray, coefficient: float, in_plane=None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The process's drag on the disc, summed over contact elements.

    Args:
        normal_N: (k,) the elements' normal forces p_e A_e [N] (<= 0: none).
        x_W: (k, 3) the elements' points [m].
        v_W: (k, 3) the disc's sliding velocity there [m/s].
        n_W: the wall's unit outward normal.
        p_WT: the disc face centre (the point the torque is about) [m].
        coefficient: c, tangential over normal force.
        in_plane: ``InPlane(v_W, n_W)``, if the caller has it already.

    Returns:
        (F [N], tau about p_WT [N.m], power [W]): the net drag force, its
        torque, and the drag's power c sum N_e |v_e| (dissipated by grinding).
    """
    N = np.maximum(np.asarray(normal_N, float), 0.0)
    if N.size == 0 or coefficient == 0.0:
        return np.zeros(3), np.zeros(3), 0.0
    v, speed = InPlane(v_W, n_W) if in_plane is None else in_plane  # the wall plane's part
    moving = speed > 1e-12
    # -c N_e v_e / |v_e| where the disc slides, 0 where it does not.
    gain = np.where(moving, (-coefficient) * N / np.where(moving, speed, 1.0), 0.0)
    f = v * gain[:, None]
    tau = _SumOfCrosses(np.asarray(x_W, float) - p_WT, f)
    return f.sum(axis=0), tau, float(coefficient * (N @ speed))


@functools.lru_cache(maxsize=64)
def _FanTriangles(face_data: tuple[int, ...]) -> np.ndarray:
    """(m, 3) vertex indices of the polygons of ``face_data`` split into fans."""
    triangles, i = [], 0
    while i < len(face_data):
        n = face_data[i]
        v = face_data[i + 1:i + 1 + n]
        triangles.extend((v[0], v[j], v[j + 1]) for j in range(1, n - 1))
        i += n + 1
    return np.array(triangles, dtype=int).reshape(-1, 3)


def SurfaceTriangles(surface) -> tuple[np.ndarray, np.ndarray]:
    """The triangles of a hydroelastic contact surface: (vertices (m, 3, 3) in W, pressures (m, 3)).

    The surface's polygons (or triangles) as triangles (polygons split into
    fans), with the pressure field's values at their vertices [Pa]; the field
    is linear over each.
    """
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
        tri = np.array([[t.vertex(j) for j in range(3)] for t in mesh.triangles()], int)
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
        tri = _FanTriangles(tuple(mesh.face_data()))
    n = mesh.num_vertices()
    V = np.array(list(map(mesh.vertex, range(n)))).reshape(-1, 3)
    P = np.fromiter(map(field.EvaluateAtVertex, range(n)), float, n)
    return V[tri], P[tri]


def TriangleElements(vertices: np.ndarray, pressures: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(area (m,), centroid (m, 3), mean pressure (m,)) of triangles (SurfaceTriangles's output).

    Each triangle's pressure is the mean of the field's values at its
    vertices, whose product with the area is the linear field's integral over it.
    """
    a = vertices[:, 0]
    cross = _CrossRows(vertices[:, 1] - a, vertices[:, 2] - a)
    area = 0.5 * np.sqrt(np.einsum("ij,ij->i", cross, cross))
    # Means over the three vertices as products (numpy's reductions over a
    # middle axis cost several times more on these small arrays).
    return (area, vertices.reshape(-1, 9) @ _MEAN_OF_3_POINTS,
            pressures @ _MEAN_OF_3_VALUES)


_MEAN_OF_3_POINTS = np.vstack([np.eye(3)] * 3) / 3.0
_MEAN_OF_3_VALUES = np.full(3, 1.0 / 3.0)


@dataclass(frozen=True)
class ContactElements:
    """The disc's contact elements at one plant step, from which GrindingProcess sums its drag.

    What a model of the process's effect on the wall needs (the material
    removal, grinding.cell.removal), so that the contact surface is taken
    apart once. The hydroelastic surfaces' triangles come first, then the
    point contacts (area 0, no triangle). Pressures and normal forces are
    those after the ``fault`` input's change of the wall (an even shift of
    the pressure, clipped at 0); ``coefficient`` is the drag's c times the
    fault's process-force factor.

    Attributes:
        triangles_W: (m, 3, 3) the hydroelastic triangles' vertices in W [m].
        vertex_pressures_Pa: (m, 3) the pressure field at them [Pa].
        points_W: (k, 3) every element's point (a triangle's centroid) [m].
        areas_m2: (k,) their areas (0 for a point contact) [m^2].
        normal_forces_N: (k,) their normal forces [N].
        sliding_speeds_m_per_s: (k,) the disc's sliding speed there, in the
            wall plane [m/s].
        coefficient: c, tangential over normal force, as applied.
        spin_W, p_WT, V_WB, p_WB: the spindle's angular velocity, the disc
            face centre, the tool body's spatial velocity and origin (for
            ``SlidingSpeeds`` at other points).
        n_W: the real wall's unit outward normal.
    """

    triangles_W: np.ndarray
    vertex_pressures_Pa: np.ndarray
    points_W: np.ndarray
    areas_m2: np.ndarray
    normal_forces_N: np.ndarray
    sliding_speeds_m_per_s: np.ndarray
    coefficient: float
    spin_W: np.ndarray
    p_WT: np.ndarray
    V_WB: np.ndarray
    p_WB: np.ndarray
    n_W: np.ndarray

    def SlidingSpeeds(self, x_W: np.ndarray) -> np.ndarray:
        """The disc's sliding speed in the wall plane at the points x_W (k, 3) [m/s]."""
        return InPlaneSliding(x_W, SlidingMotion(self.p_WT, self.spin_W, self.V_WB, self.p_WB),
                              PlaneProjector(self.n_W))[1]

    def Power(self) -> float:
        """The drag's power c sum N_e |v_e| [W] (GrindingForce's third value)."""
        return float(self.coefficient * np.maximum(self.normal_forces_N, 0.0)
                     @ self.sliding_speeds_m_per_s)


def NoContactElements(n_W: np.ndarray | None = None) -> ContactElements:
    """ContactElements without contact (what GrindingProcess reports before the first step)."""
    z3 = np.zeros(3)
    return ContactElements(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                           np.zeros(0), np.zeros(0), 0.0, z3, z3, np.zeros(6), z3,
                           np.array([0.0, 0.0, 1.0]) if n_W is None else np.asarray(n_W, float))


# The vectors of GrindingProcess's contact_truth output, in order.
CONTACT_TRUTH_LAYOUT = (
    ("contact_force_W", 3), ("contact_moment_W", 3), ("contact_centroid_W", 3),
    ("process_force_W", 3), ("process_torque_W", 3), ("disc_position_W", 3),
    ("disc_velocity_W", 3), ("tool_axis_W", 3), ("tool_x_W", 3), ("process_power_W", 1))
_TRUTH = sum(size for _, size in CONTACT_TRUTH_LAYOUT)
_APPLIED = slice(_TRUTH, _TRUTH + 6)  # [torque, force] applied at To, in W


@StationBlock
class GrindingProcess(LeafSystem):
    """Applies the grinding process's wrench to the tool and reports the contact's truth.

    The contact results come from the plant's sampled output ports (the last
    step's), so this block adds no algebraic loop.

    .. pydrake_system::

        name: GrindingProcess
        input_ports:
        - contact_results
        - body_poses
        - body_spatial_velocities
        - fault (optional)
        output_ports:
        - applied_spatial_force
        - contact_truth
        - contact_elements

    ``contact_truth`` holds, in the order of CONTACT_TRUTH_LAYOUT (W;
    grinding.framework.selectors.AddSelectors names them): ``contact_force_W``,
    the wall's total force on the disc (contact only, the process force
    excluded), ``contact_moment_W``, its moment about the disc face centre
    To (the centre of pressure follows from the two,
    grinding.evaluation.metrics.CentreOfPressure), ``contact_centroid_W``, the
    normal-force-weighted centroid of the contact surfaces (To without
    contact), ``process_force_W`` and ``process_torque_W`` (the drag's
    wrench at To, module doc), ``disc_position_W`` (To), ``disc_velocity_W``
    (To's velocity), ``tool_axis_W`` (Tz), ``tool_x_W`` (Tx) and
    ``process_power_W`` (1: the drag's power, GrindingForce's third value).
    All are simulation ground truth for metrics, never controller inputs.
    ``contact_elements`` (abstract, :class:`ContactElements`) holds the
    elements the process force was summed over, for the material removal.

    Optional ``fault`` input (2; declared with ``wall_stiffness_N_per_m``,
    fed by grinding.cell.faults.FaultSchedule): [the wall face's displacement
    toward the tool delta [m] (negative: a recess), process-force factor]. The
    displaced face changes the contact's normal force by
    ``grinding.cell.faults.DisplacedWallForce`` (k delta in contact; a recess
    deeper than the disc's depth takes it all): an even change of the
    pressure over the patch, applied along the wall normal at the patch's
    area centroid (a recess scales the in-plane part, friction, with it),
    each element's normal force changing by its share of the area; the
    factor scales the drag (a stalling spindle). ``contact_force_W`` and ``contact_moment_W``
    are then those of the resulting contact. Unconnected, nothing changes.
    """

    def __init__(self, plant, tool_body, tool_frame, disc_geometry, X_WP: RigidTransform,
                 scenario_tool, wall_stiffness_N_per_m: float | None = None):
        """
        Args:
            plant: The cell's plant (for the number of bodies).
            tool_body: The spindle-and-disc body.
            tool_frame: T, the disc face centre's frame on it.
            disc_geometry: The disc's collision GeometryId.
            X_WP: The wall face's pose in the cell (its normal is Pz).
            scenario_tool: The scenario's ``tool`` section.
            wall_stiffness_N_per_m: The contact's stiffness, for the fault
                input (declared only when given).
        """
        super().__init__()
        self._disc = disc_geometry
        self._tool_index = tool_body.index()
        self._X_BT = tool_frame.GetFixedPoseInBodyFrame()
        self._n_W = X_WP.rotation().matrix()[:, 2].copy()
        self._in_plane = PlaneProjector(self._n_W)
        self._p_WP = X_WP.translation().copy()
        self._c = scenario_tool.tangential_force_coefficient
        self._w = scenario_tool.spindle_rpm * RPM_TO_RAD_PER_S
        self._radius = scenario_tool.disc_diameter_m / 2
        self._k_wall = wall_stiffness_N_per_m
        self._contact = self.DeclareAbstractInputPort("contact_results", Value(ContactResults()))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", Value([RigidTransform()] * plant.num_bodies()))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", Value([SpatialVelocity()] * plant.num_bodies()))
        self._fault = (None if wall_stiffness_N_per_m is None
                       else self.DeclareVectorInputPort("fault", 2))
        # The cache holds (the truth and the applied wrench as one vector, ContactElements).
        self._cache = self.DeclareCacheEntry(
            "process",
            ValueProducer(allocate=Value[object]((np.zeros(_TRUTH + 6), NoContactElements(
                self._n_W))).Clone, calc=Timed(self, self._CalcProcess)),
            prerequisites_of_calc={self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort(
            "applied_spatial_force", lambda: Value([ExternallyAppliedSpatialForce()]),
            self._CalcApplied, prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort(
            "contact_truth", _TRUTH,
            lambda context, out: out.SetFromVector(self._cache.Eval(context)[0][:_TRUTH]),
            prerequisites_of_calc={self._cache.ticket()})
        self.DeclareAbstractOutputPort(
            "contact_elements", lambda: Value[object](NoContactElements(self._n_W)),
            lambda context, out: out.set_value(self._cache.Eval(context)[1]),
            prerequisites_of_calc={self._cache.ticket()})

    def _DiscContact(self, results: ContactResults, p_WT: np.ndarray):
        """The wall's force on the disc, its moment about p_WT, and the contact elements.

        Hydroelastic F_Ac_W acts at the surface's centroid on the body of
        geometry M; a point pair's contact_force() acts on the body of
        geometry B. Returns (F, M, [(areas (k,), normal forces (k,), points (k, 3),
        triangles (k, 3, 3), vertex pressures (k, 3))]); a point contact's
        area is 0 and it has no triangle (0 rows).
        """
        F, M, elements = np.zeros(3), np.zeros(3), []
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            sign = (1.0 if self._disc == surface.id_M()
                    else -1.0 if self._disc == surface.id_N() else 0.0)
            if not sign:
                continue
            F_Ac = info.F_Ac_W()
            f = sign * np.asarray(F_Ac.translational())
            F += f
            M += sign * np.asarray(F_Ac.rotational()) + Cross(surface.centroid() - p_WT, f)
            triangles, pressures = SurfaceTriangles(surface)
            area, x, p = TriangleElements(triangles, pressures)
            elements.append((area, area * p, x, triangles, pressures))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pair = info.point_pair()
            sign = (-1.0 if self._disc == pair.id_A else 1.0 if self._disc == pair.id_B else 0.0)
            if not sign:
                continue
            f = sign * np.asarray(info.contact_force())
            x = np.asarray(info.contact_point())
            F += f
            M += Cross(x - p_WT, f)
            elements.append((np.zeros(1), np.array([max(float(f @ self._n_W), 0.0)]),
                             x.reshape(1, 3), np.zeros((0, 3, 3)), np.zeros((0, 3))))
        return F, M, elements

    def _CalcProcess(self, context, value) -> None:
        results = self._contact.Eval(context)
        X_WB = self._poses.Eval(context)[self._tool_index]
        V_WB = self._velocities.Eval(context)[self._tool_index].get_coeffs()
        X_WT = X_WB @ self._X_BT
        p_WT, R_WT = X_WT.translation(), X_WT.rotation().matrix()
        F_contact, M_contact, elements = self._DiscContact(results, p_WT)
        if len(elements) == 1:  # one surface (or point): nothing to join
            A_e, N_e, x_e, triangles, pressures = elements[0]
        elif elements:
            A_e, N_e, x_e, triangles, pressures = (
                np.concatenate([e[i] for e in elements]) for i in range(5))
        else:
            A_e, N_e, x_e = np.zeros(0), np.zeros(0), np.zeros((0, 3))
            triangles, pressures = np.zeros((0, 3, 3)), np.zeros((0, 3))
        N = float(N_e.sum())
        centroid = (N_e @ x_e) / N if N > 0.0 else p_WT
        scale = 1.0
        extra = np.zeros(3)
        if self._fault is not None and self._fault.HasValue(context):
            shift, scale = self._fault.Eval(context)
            if shift != 0.0:
                N_wall = float(F_contact @ self._n_W)
                gap = DiscWallDistance(p_WT, R_WT[:, 2], self._radius, self._p_WP, self._n_W)
                dN = DisplacedWallForce(N_wall, gap, shift, self._k_wall)
                # The face moved evenly: the pressure changes by the same
                # amount over the patch, so dN acts at the patch's area
                # centroid (the disc centre without a patch) and each
                # element's normal force changes by its share of the area;
                # under a recess the in-plane part (friction) shrinks with
                # the normal force.
                area = float(A_e.sum())
                point = (A_e @ x_e) / area if area > 0.0 else p_WT
                ratio = (N_wall + dN) / N_wall if N_wall > 0.0 else 1.0
                in_plane = F_contact - self._n_W * N_wall
                extra = self._n_W * dN + (min(ratio, 1.0) - 1.0) * in_plane
                if area > 0.0:
                    N_e = np.maximum(N_e + A_e * (dN / area), 0.0)
                    pressures = np.maximum(pressures + dN / area, 0.0)
                F_contact = F_contact + extra
                M_contact = M_contact + Cross(point - p_WT, extra)
                centroid = point
        spin = self._w * R_WT[:, 2]
        if N_e.size:
            v_e, speeds = InPlaneSliding(
                x_e, SlidingMotion(p_WT, spin, V_WB, X_WB.translation()), self._in_plane)
            f, tau, power = GrindingForce(N_e, x_e, v_e, self._n_W, p_WT, scale * self._c,
                                          (v_e, speeds))
        else:  # no contact: no drag
            speeds, f, tau, power = np.zeros(0), np.zeros(3), np.zeros(3), 0.0
        contact = ContactElements(
            triangles, pressures, x_e, A_e, N_e, speeds,
            scale * self._c, spin, p_WT.copy(), np.asarray(V_WB, float).copy(),
            X_WB.translation().copy(), self._n_W)
        value.set_value((np.concatenate([
            F_contact, M_contact, centroid, f, tau, p_WT,
            V_WB[3:] + Cross(V_WB[:3], p_WT - X_WB.translation()), R_WT[:, 2], R_WT[:, 0], [power],
            tau + Cross(centroid - p_WT, extra), f + extra]), contact))

    def _CalcApplied(self, context, output) -> None:
        data = self._cache.Eval(context)[0]
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._tool_index
        force.p_BoBq_B = self._X_BT.translation()
        force.F_Bq_W = SpatialForce(data[_APPLIED][:3], data[_APPLIED][3:])
        output.set_value([force])
