"""The iiwa 7 model: URDF and numpy chain agree, kinematics is right, the plane is reachable."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation

from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.task.scenario import list_scenarios, load_scenario


def _floats(text):
    return np.array([float(v) for v in text.split()])


@pytest.fixture(scope='module')
def urdf():
    return ET.parse(iiwa7.urdf_path()).getroot()


@pytest.fixture(scope='module')
def bullet():
    client = pybullet.connect(pybullet.DIRECT)
    robot = pybullet.loadURDF(str(iiwa7.urdf_path()), useFixedBase=True, physicsClientId=client)
    links = {pybullet.getJointInfo(robot, j, physicsClientId=client)[12].decode(): j
             for j in range(pybullet.getNumJoints(robot, physicsClientId=client))}
    yield client, robot, links
    pybullet.disconnect(physicsClientId=client)


def _random_q(n, seed=0):
    return np.random.default_rng(seed).uniform(iiwa7.LOWER_LIMITS, iiwa7.UPPER_LIMITS, (n, 7))


# -- the URDF ------------------------------------------------------------------------------------

def test_urdf_chain_and_limits_match_the_numpy_model(urdf):
    joints = {j.get('name'): j for j in urdf.findall('joint')}
    for i, name in enumerate(iiwa7.JOINT_NAMES):
        j = joints[name]
        assert j.get('type') == 'revolute'
        assert j.find('parent').get('link') == f'lbr_link_{i}'
        assert j.find('child').get('link') == f'lbr_link_{i + 1}'
        np.testing.assert_allclose(_floats(j.find('origin').get('xyz')), iiwa7.JOINT_ORIGINS[i])
        np.testing.assert_allclose(_floats(j.find('origin').get('rpy')), 0.0)
        np.testing.assert_allclose(_floats(j.find('axis').get('xyz')), iiwa7.JOINT_AXES[i])
        limit = j.find('limit')
        assert float(limit.get('lower')) == pytest.approx(iiwa7.LOWER_LIMITS[i], abs=1e-6)
        assert float(limit.get('upper')) == pytest.approx(iiwa7.UPPER_LIMITS[i], abs=1e-6)
        assert float(limit.get('velocity')) == pytest.approx(iiwa7.VELOCITY_LIMITS[i], abs=1e-6)
        assert float(limit.get('effort')) == pytest.approx(iiwa7.EFFORT_LIMITS[i])
    ee = joints['lbr_joint_ee']
    assert (ee.get('type'), ee.find('parent').get('link'), ee.find('child').get('link')) == \
        ('fixed', 'lbr_link_7', 'lbr_link_ee')
    np.testing.assert_allclose(_floats(ee.find('origin').get('xyz')), iiwa7.EE_OFFSET)


def test_data_sheet_numbers():
    # KUKA LBR iiwa 7 R800: limits in degrees and degrees per second.
    np.testing.assert_allclose(np.degrees(iiwa7.POSITION_LIMITS),
                               [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(np.degrees(iiwa7.VELOCITY_LIMITS),
                               [98, 98, 100, 130, 140, 180, 180])
    # Base to A2, A2 to A4, A4 to A6, A6 to the flange along the arm's axis.
    z = np.cumsum(iiwa7.JOINT_ORIGINS[:, 2])
    assert z[1] == pytest.approx(0.340)
    assert z[3] - z[1] == pytest.approx(0.400)
    assert z[5] - z[3] == pytest.approx(0.400)
    assert z[6] + iiwa7.EE_OFFSET[2] - z[5] == pytest.approx(0.126)
    assert iiwa7.EE_OFFSET[2] == pytest.approx(0.035)


def test_urdf_masses_and_inertias_are_plausible(urdf):
    links = {link.get('name'): link for link in urdf.findall('link')}
    arm = [f'lbr_link_{i}' for i in range(8)]
    masses = [float(links[n].find('inertial/mass').get('value')) for n in arm]
    assert sum(masses) == pytest.approx(23.9, abs=0.01)
    for name, link in links.items():
        inertia = link.find('inertial/inertia')
        ixx, iyy, izz = (float(inertia.get(k)) for k in ('ixx', 'iyy', 'izz'))
        assert min(ixx, iyy, izz) > 0, name
        # Principal moments of a real body obey the triangle inequality.
        assert ixx + iyy >= izz and iyy + izz >= ixx and izz + ixx >= iyy, name
    for name in arm[1:]:
        radii = [float(g.get('radius')) for g in links[name].findall('collision/geometry/*')]
        assert radii and 0.04 <= max(radii) <= 0.08, name


# -- forward kinematics --------------------------------------------------------------------------

def test_zero_configuration_is_straight_up():
    position, quat = iiwa7.forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(position, [0.0, 0.0, 1.266], atol=1e-12)
    np.testing.assert_allclose(quat, [0.0, 0.0, 0.0, 1.0], atol=1e-12)


def test_known_bent_configurations():
    # A2 at +90 deg lays the whole arm along +x at the shoulder's height.
    q = np.zeros(7)
    q[1] = math.pi / 2
    position, _ = iiwa7.forward_kinematics(q)
    np.testing.assert_allclose(position, [0.926, 0.0, 0.340], atol=1e-12)
    # A4 turns about -y: +90 deg points the forearm along -x from the elbow.
    q = np.zeros(7)
    q[3] = math.pi / 2
    position, _ = iiwa7.forward_kinematics(q)
    np.testing.assert_allclose(position, [-0.526, 0.0, 0.740], atol=1e-12)
    # The rest posture points the tool down.
    _, rotation = iiwa7.ee_transform(iiwa7.Q_REST)
    assert np.degrees(np.linalg.norm(iiwa7.orientation_error(rotation, iiwa7.TOOL_DOWN))) < 0.5


def test_forward_kinematics_matches_pybullet(bullet):
    client, robot, links = bullet
    q = _random_q(100, seed=1)
    positions, quats = iiwa7.forward_kinematics(q)
    worst_position, worst_angle = 0.0, 0.0
    for qi, p, quat in zip(q, positions, quats):
        for j, v in enumerate(qi):
            pybullet.resetJointState(robot, j, v, physicsClientId=client)
        state = pybullet.getLinkState(robot, links['lbr_link_ee'], computeForwardKinematics=True,
                                      physicsClientId=client)
        worst_position = max(worst_position, np.linalg.norm(np.array(state[4]) - p))
        relative = Rotation.from_quat(state[5]) * Rotation.from_quat(quat).inv()
        worst_angle = max(worst_angle, relative.magnitude())
    assert worst_position < 1e-3
    assert worst_angle < 1e-4


def test_batch_and_single_configuration_agree():
    q = _random_q(20, seed=2)
    positions, quats = iiwa7.forward_kinematics(q)
    jacs = iiwa7.jacobian(q)
    for i, qi in enumerate(q):
        p, quat = iiwa7.forward_kinematics(qi)
        np.testing.assert_allclose(p, positions[i], atol=1e-12)
        np.testing.assert_allclose(quat, quats[i], atol=1e-12)
        np.testing.assert_allclose(iiwa7.jacobian(qi), jacs[i], atol=1e-12)
    assert iiwa7.jacobian(q.reshape(4, 5, 7)).shape == (4, 5, 6, 7)


def test_quaternions_and_matrices_in_closed_form_match_scipy():
    rotations = Rotation.random(500, random_state=6)
    special = Rotation.from_quat([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1],
                                  [0, 0.6, 0.8, 0]])
    for r in [*rotations, *special]:
        np.testing.assert_allclose(iiwa7.matrix_to_quaternion(r.as_matrix()),
                                   r.as_quat(canonical=True), atol=1e-12)
        np.testing.assert_allclose(iiwa7.quaternion_to_matrix(2.0 * r.as_quat()), r.as_matrix(),
                                   atol=1e-12)
    for bad in ([0, 0, 0, 0], [np.nan, 0, 0, 1], [1, 0, 0]):
        with pytest.raises(DataError, match='quaternion'):
            iiwa7.quaternion_to_matrix(bad)


def test_a_tool_offset_moves_the_pose_along_the_flange_axes():
    q = iiwa7.Q_REST
    flange, quat = iiwa7.forward_kinematics(q)
    tcp, tcp_quat = iiwa7.forward_kinematics(q, tool_offset=[0.0, 0.0, 0.08])
    # Tool down: the flange's z points down, so a stylus 8 cm along it ends 8 cm lower.
    np.testing.assert_allclose(tcp - flange, [0.0, 0.0, -0.08], atol=1e-3)
    np.testing.assert_allclose(tcp_quat, quat)
    batch, _ = iiwa7.forward_kinematics(np.stack([q, q]), tool_offset=[0.0, 0.0, 0.08])
    np.testing.assert_allclose(batch, [tcp, tcp], atol=1e-12)


def test_jacobian_matches_finite_differences():
    eps = 1e-6
    for q in _random_q(10, seed=3):
        p0, r0 = iiwa7.ee_transform(q)
        numeric = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            p1, r1 = iiwa7.ee_transform(q + dq)
            numeric[:3, i] = (p1 - p0) / eps
            numeric[3:, i] = Rotation.from_matrix(r1 @ r0.T).as_rotvec() / eps
        np.testing.assert_allclose(iiwa7.jacobian(q), numeric, atol=1e-5)


def test_orientation_error_is_the_relative_rotation_vector():
    a = Rotation.random(200, random_state=4)
    b = Rotation.random(200, random_state=5)
    expected = (b * a.inv()).as_rotvec()
    np.testing.assert_allclose(iiwa7.orientation_error(a.as_matrix(), b.as_matrix()), expected,
                               atol=1e-9)
    for i in range(5):
        np.testing.assert_allclose(
            iiwa7.orientation_error(a[i].as_matrix(), b[i].as_matrix()), expected[i], atol=1e-9)
    half_turn = Rotation.from_rotvec([0.0, 0.0, math.pi]).as_matrix()
    assert np.linalg.norm(iiwa7.orientation_error(np.eye(3), half_turn)) == pytest.approx(math.pi)


def test_orientation_error_holds_near_a_half_turn_in_every_form():
    """Within 1e-3 .. 1e-11 rad of pi the cosine of the angle rounds towards -1, and the closed
    form, which lost the angle there before, must not be used: the batched, single and float
    forms all give the relative rotation."""
    a = Rotation.random(300, random_state=6)
    axes = Rotation.random(300, random_state=7).as_rotvec()
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = math.pi - 10.0 ** -np.arange(3, 12).repeat(34)[:300]
    b = Rotation.from_rotvec(axes * angles[:, None]) * a
    expected = b * a.inv()

    def off(vectors):   # the angle between each result's rotation and the expected one
        return (Rotation.from_rotvec(np.atleast_2d(vectors)) * expected.inv()).magnitude()

    ra, rb = a.as_matrix(), b.as_matrix()
    assert off(iiwa7.orientation_error(ra, rb)).max() < 1e-9
    single = [iiwa7.orientation_error(ra[i], rb[i]) for i in range(300)]
    rows = [iiwa7.orientation_error_rows(ra[i].tolist(), rb[i].tolist()) for i in range(300)]
    assert off(single).max() < 1e-9 and off(rows).max() < 1e-9
    np.testing.assert_allclose(
        [iiwa7.orientation_error_rows(x.tolist(), y.tolist()) for x, y in
         zip(Rotation.random(50, random_state=8).as_matrix(),
             Rotation.random(50, random_state=9).as_matrix())],
        iiwa7.orientation_error(Rotation.random(50, random_state=8).as_matrix(),
                                Rotation.random(50, random_state=9).as_matrix()), atol=1e-9)


def test_bad_joint_positions_raise():
    with pytest.raises(DataError, match='q'):
        iiwa7.forward_kinematics(np.zeros(6))
    with pytest.raises(DataError, match='NaN'):
        iiwa7.jacobian(np.full(7, np.nan))


# -- inverse kinematics --------------------------------------------------------------------------

def test_plane_inverse_kinematics_reaches_points_tool_down():
    xy = np.array([[0.55, 0.0], [0.45, 0.15], [0.70, -0.12], [0.60, 0.2]])
    q = iiwa7.inverse_kinematics_plane(xy, 0.30)
    position, rotation = iiwa7.ee_transform(q)
    np.testing.assert_allclose(position[:, :2], xy, atol=1e-5)
    np.testing.assert_allclose(position[:, 2], 0.30, atol=1e-5)
    angles = np.linalg.norm(iiwa7.orientation_error(rotation, iiwa7.TOOL_DOWN), axis=-1)
    assert np.all(angles < 1e-4)
    assert np.all(np.abs(q) <= iiwa7.POSITION_LIMITS - iiwa7.JOINT_MARGIN + 1e-9)
    quats = iiwa7.forward_kinematics(q)[1]
    np.testing.assert_allclose(np.abs(quats @ TOOL_DOWN_QUAT), 1.0, atol=1e-8)
    single = iiwa7.inverse_kinematics_plane(xy[1], 0.30)
    np.testing.assert_allclose(iiwa7.ee_transform(single)[0][:2], xy[1], atol=1e-5)


def test_reach_is_an_annulus_set_by_the_elbow_limit():
    # Tool down, the wrist (A6) sits 0.126 m above the flange; its distance from the shoulder (A2)
    # depends on A4 alone: sqrt(0.32 (1 + cos A4)), between 0.4 * sqrt(2 (1 + cos 117 deg)) with
    # the joint margin and 0.8 m when stretched.
    z = 0.30
    dz = z + 0.126 - 0.340
    a4 = iiwa7.POSITION_LIMITS[3] - iiwa7.JOINT_MARGIN
    inner = math.sqrt(0.32 * (1.0 + math.cos(a4)) - dz ** 2)
    outer = math.sqrt(0.8 ** 2 - dz ** 2)
    radii = np.array([inner - 0.005, inner + 0.005, outer - 0.01, outer + 0.005])
    _, distance, _ = iiwa7.inverse_kinematics(np.stack([radii, 0 * radii, 0 * radii + z], -1))
    assert distance[0] > 1e-3 and distance[3] > 1e-3
    assert distance[1] < 1e-5 and distance[2] < 1e-5
    with pytest.raises(ConfigError, match='not reachable'):
        iiwa7.inverse_kinematics_plane([inner - 0.005, 0.0], z)


def _visited_area(scenario):
    """A grid (in metres) over the bounding box of the start region, the goal region and the
    routes' waypoints: where demonstrations, resets and evaluations take the end effector.  In
    a 3-D scenario the box has a height too (the goal's ball reaches below the plane)."""
    pts = [scenario.start.center - scenario.start.half_extent,
           scenario.start.center + scenario.start.half_extent,
           scenario.goal.center - scenario.goal.radius,
           scenario.goal.center + scenario.goal.radius]
    pts += [w for r in scenario.routes for w in r.waypoints]
    lo, hi = np.min(pts, axis=0), np.max(pts, axis=0)
    axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, (12, 12, 5))]
    grid = np.meshgrid(*axes)
    return scenario.to_plane3(np.stack([g.ravel() for g in grid], -1))


@pytest.mark.parametrize('name', list_scenarios())
def test_scenario_area_is_reachable_tool_down(name):
    scenario = load_scenario(name)
    points = _visited_area(scenario)
    _, distance, angle = iiwa7.inverse_kinematics(points)
    bad = distance > 2e-3
    assert bad.sum() == 0, (
        f'{name}: {bad.sum()} of {len(points)} points of the scenario area are out of reach '
        f'tool-down, e.g. {np.round(points[bad][0], 3).tolist()} m (plane '
        f'{scenario.plane.origin.tolist()}, scale {scenario.plane.scale})')
    assert np.all(angle < 1e-3)
