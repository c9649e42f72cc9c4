"""Forward kinematics: conventions, closed-form cases, joint space, equilibrium selection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ctr_core import InvalidJointsError, Robot, load_description, load_robot
from ctr_core.description import description_from_mapping


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


def planar_tip(arcs: list[tuple[float, float]]) -> np.ndarray:
    """Tip (y, z) of a planar chain of (curvature, length) arcs bending toward -y from +z."""
    y = z = heading = 0.0
    for curvature, length in arcs:
        if curvature == 0.0:
            y -= length * math.sin(heading)
            z += length * math.cos(heading)
        else:
            end = heading + curvature * length
            y += (math.cos(end) - math.cos(heading)) / curvature
            z += (math.sin(end) - math.sin(heading)) / curvature
            heading = end
    return np.array([y, z])


def rotate_z(vector: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1], vector[2]])


def table1_with(**overrides_per_tube: dict) -> Robot:
    description = load_description()
    tubes = []
    for index, tube in enumerate(description.tubes):
        data = {field: getattr(tube, field) for field in (
            "precurvature", "inner_diameter", "outer_diameter", "straight_length",
            "curved_length", "youngs_modulus", "shear_modulus")}
        data.update(overrides_per_tube.get(f"tube_{index + 1}", {}))
        tubes.append(data)
    return Robot(description_from_mapping({"name": "custom", "tubes": tubes}))


@pytest.mark.parametrize("alpha_1", [0.0, math.pi / 2, -2.0, 3.0])
def test_single_exposed_tube_is_exact_circular_arc(robot: Robot, alpha_1: float) -> None:
    lengths = robot.lengths
    # Tubes 2 and 3 pulled back to the base: only tube 1's curved section is out.
    beta_1 = -lengths[0] + 0.07
    q = np.array([beta_1, -lengths[1], -lengths[2], alpha_1, 0.3, -1.0])
    result = robot.forward(q)
    kappa = robot.description.tubes[0].precurvature
    exposed = lengths[0] + beta_1
    in_plane = np.array([0.0, -(1 - math.cos(kappa * exposed)) / kappa,
                         math.sin(kappa * exposed) / kappa])
    assert result.converged and result.stable and not result.snapped
    np.testing.assert_allclose(result.base_torsion, 0.0, atol=1e-12)
    np.testing.assert_allclose(result.position, rotate_z(in_plane, alpha_1), atol=1e-9)
    # Tip frame: tube 1's material frame rotated about its x axis by the arc angle.
    expected_tangent = rotate_z(np.array([0.0, -math.sin(kappa * exposed),
                                          math.cos(kappa * exposed)]), alpha_1)
    np.testing.assert_allclose(result.rotation[:, 2], expected_tangent, atol=1e-9)
    np.testing.assert_allclose(result.rotation[:, 0],
                               [math.cos(alpha_1), math.sin(alpha_1), 0.0], atol=1e-9)


def test_convention_one_curved_tube_bends_toward_minus_y() -> None:
    straight_outer = table1_with(tube_2={"precurvature": 0.0}, tube_3={"precurvature": 0.0})
    tip = straight_outer.forward(np.zeros(6)).position
    assert tip[1] < -0.01 and abs(tip[0]) < 1e-12 and tip[2] > 0.4
    turned = straight_outer.forward(np.array([0, 0, 0, math.pi / 2, 0, 0])).position
    # Right-handed rotation about +z takes the -y bend to +x.
    np.testing.assert_allclose(turned, [-tip[1], tip[0], tip[2]], atol=1e-9)


def test_stiffness_weighted_curvature_with_straight_outer_tubes() -> None:
    custom = table1_with(tube_2={"precurvature": 0.0}, tube_3={"precurvature": 0.0})
    tubes = custom.description.tubes
    bending = custom.description.array("bending_stiffness")
    result = custom.forward(np.zeros(6))
    kappa_1 = tubes[0].precurvature
    ends = custom.lengths
    bend_start = tubes[0].straight_length
    arcs = [
        (0.0, bend_start),
        (bending[0] * kappa_1 / (bending[0] + bending[1]), ends[1] - bend_start),
        (kappa_1, ends[0] - ends[1]),
    ]
    y, z = planar_tip(arcs)
    np.testing.assert_allclose(result.position, [0.0, y, z], atol=1e-9)
    np.testing.assert_allclose(result.base_torsion, 0.0, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 1.2])
def test_aligned_planes_give_planar_arc_without_torsion(robot: Robot, alpha: float) -> None:
    tubes = robot.description.tubes
    bending = robot.description.array("bending_stiffness")
    q = np.array([0.0, 0.0, 0.0, alpha, alpha, alpha])
    result = robot.forward(q)
    np.testing.assert_allclose(result.base_torsion, 0.0, atol=1e-10)
    k1, k2, k3 = bending
    c1, c2, c3 = (tube.precurvature for tube in tubes)
    l1, l2, l3 = robot.lengths
    s2 = tubes[1].straight_length
    s3 = tubes[2].straight_length
    s1 = tubes[0].straight_length
    total = k1 + k2 + k3
    # Breakpoints at full extension: tube 3 straight to 10 mm, curved to 15 mm; tube 2 curved
    # from 332 mm to 445 mm, tube 1 from 431 mm to 534 mm.
    arcs = [
        (0.0, s3),
        (k3 * c3 / total, l3 - s3),
        (0.0, s2 - l3),
        (k2 * c2 / (k1 + k2), s1 - s2),
        ((k1 * c1 + k2 * c2) / (k1 + k2), l2 - s1),
        (c1, l1 - l2),
    ]
    y, z = planar_tip(arcs)
    np.testing.assert_allclose(result.position, rotate_z(np.array([0.0, y, z]), alpha), atol=1e-9)


def test_shooting_residuals_and_batch(robot: Robot) -> None:
    rng = np.random.default_rng(7)
    joints = np.array([robot.sample_joints(rng) for _ in range(60)])
    singles = [robot.forward(q) for q in joints]
    assert all(result.converged and result.residual <= 1e-9 for result in singles)
    batch = robot.forward_batch(joints)
    np.testing.assert_array_equal(batch.position, np.array([s.position for s in singles]))
    np.testing.assert_array_equal(batch.base_torsion, np.array([s.base_torsion for s in singles]))
    assert batch.converged.all() and batch.stable.all() and not batch.snapped.any()
    warm = robot.forward_batch(joints, warm_start=batch.base_torsion)
    np.testing.assert_allclose(warm.position, batch.position, atol=1e-12)
    assert not warm.snapped.any()


def test_torque_free_plane_and_energy_order(robot: Robot) -> None:
    torsional = robot.description.array("torsional_stiffness")
    rng = np.random.default_rng(11)
    for _ in range(15):
        q = robot.sample_joints(rng)
        found = robot.equilibria(q)
        assert found, f"no equilibrium found for {q}"
        energies = [result.energy for result in found]
        assert energies == sorted(energies)
        for result in found:
            assert result.residual <= 1e-9
            assert abs(torsional @ result.base_torsion) <= 1e-9 * torsional.max()
        stateless = robot.forward(q)
        stable_energies = [result.energy for result in found if result.stable]
        assert stateless.stable
        assert stateless.energy == pytest.approx(min(stable_energies), abs=1e-15)


def test_backbone_starts_at_base_and_ends_at_tip(robot: Robot) -> None:
    result = robot.forward(robot.sample_joints(np.random.default_rng(2)))
    points = result.backbone
    np.testing.assert_array_equal(points[0], 0.0)
    # Recording uses finer steps where tubes interact: same tip to far below a micrometre.
    np.testing.assert_allclose(points[-1], result.position, atol=1e-7)
    arc_length = np.linalg.norm(np.diff(points, axis=0), axis=1).sum()
    exposed = robot.lengths[0] + result.joints[0]
    assert arc_length == pytest.approx(exposed, rel=1e-3)
    assert (np.linalg.norm(np.diff(points, axis=0), axis=1) <= 2.1e-3).all()


def test_rotation_is_orthonormal(robot: Robot) -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        rotation = robot.forward(robot.sample_joints(rng)).rotation
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
        assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-9)


# Joint space --------------------------------------------------------------------------------


def test_home_is_valid_and_fully_extended(robot: Robot) -> None:
    assert robot.is_valid(robot.home_joints)
    result = robot.forward(robot.home_joints)
    # All tubes out with aligned planes: a planar shape bending toward -y.
    assert result.converged and result.stable
    assert abs(result.position[0]) < 1e-12 and result.position[1] < -0.1
    arc_length = np.linalg.norm(np.diff(result.backbone, axis=0), axis=1).sum()
    assert arc_length == pytest.approx(robot.lengths[0], rel=1e-4)


@pytest.mark.parametrize("q", [
    [0.001, 0, 0, 0, 0, 0],                     # beta_3 > 0
    [0, -0.01, 0, 0, 0, 0],                     # beta_1 > beta_2
    [-0.2, 0.0, -0.001, 0, 0, 0],               # beta_2 > beta_3
    [0, 0, -0.02, 0, 0, 0],                     # tube 3 behind the base
    [-0.2, -0.0, 0.0, 0, 0, 0],                 # tube 1 shorter out than tube 2
    [float("nan"), 0, 0, 0, 0, 0],
    [0, 0, 0, float("inf"), 0, 0],
])
def test_invalid_joints_are_rejected(robot: Robot, q: list[float]) -> None:
    assert not robot.is_valid(q)
    with pytest.raises(InvalidJointsError):
        robot.forward(q)


def test_wrong_shape_is_rejected(robot: Robot) -> None:
    assert not robot.is_valid([0.0] * 5)
    with pytest.raises(InvalidJointsError, match="shape"):
        robot.forward(np.zeros(7))
    with pytest.raises(InvalidJointsError):
        robot.clip([0.0, float("nan"), 0, 0, 0, 0])


def test_clip_gives_nearest_valid_configuration(robot: Robot) -> None:
    rng = np.random.default_rng(3)
    valid_samples = np.array([robot.sample_joints(rng)[:3] for _ in range(20000)])
    for _ in range(40):
        q = np.concatenate([rng.uniform(-0.7, 0.2, 3), rng.uniform(-20, 20, 3)])
        clipped = robot.clip(q)
        assert robot.is_valid(clipped, tolerance=1e-12)
        assert np.all(clipped[3:] >= -math.pi) and np.all(clipped[3:] < math.pi)
        np.testing.assert_allclose(np.cos(clipped[3:]), np.cos(q[3:]), atol=1e-9)
        np.testing.assert_allclose(np.sin(clipped[3:]), np.sin(q[3:]), atol=1e-9)
        distance = np.linalg.norm(clipped[:3] - q[:3])
        assert distance <= np.linalg.norm(valid_samples - q[:3], axis=1).min() + 1e-12
        np.testing.assert_allclose(robot.clip(clipped), clipped, atol=1e-15)


def test_extension_limits_at_names_the_bounds_a_configuration_lies_on(robot: Robot) -> None:
    names = [name for name, _, _ in Robot.EXTENSION_LIMITS]
    # Home: all tubes out, bases together.
    assert robot.extension_limits_at(robot.home_joints) == [names[0], names[2], names[4]]
    lengths = robot.lengths
    outer, middle_gap, inner_gap = -lengths[2], 0.1, lengths[0] - lengths[1]
    q = [outer - middle_gap - inner_gap, outer - middle_gap, outer, 1.0, 2.0, 3.0]
    assert robot.extension_limits_at(q) == [names[1], names[5]]
    q[2] = outer + 2e-4  # 0.2 mm off the bound: not on it, unless the tolerance says so
    assert robot.extension_limits_at(q) == [names[5]]
    assert robot.extension_limits_at(q, tolerance=3e-4) == [names[1], names[5]]
    rng = np.random.default_rng(5)
    assert not any(robot.extension_limits_at(robot.sample_joints(rng), tolerance=1e-9)
                   for _ in range(50))  # interior points almost surely
    # Every clipped step outward lands on the bound it crossed.
    assert names[0] in robot.extension_limits_at(robot.clip([-0.2, -0.1, 0.004, 0, 0, 0]))
    with pytest.raises(InvalidJointsError, match="shape"):
        robot.extension_limits_at([0.0] * 5)


def test_sample_joints_is_uniform_over_valid_space(robot: Robot) -> None:
    rng = np.random.default_rng(0)
    samples = np.array([robot.sample_joints(rng) for _ in range(20000)])
    assert all(robot.is_valid(q) for q in samples[:2000])
    # Rejection sampling from the bounding box is uniform by construction: compare means.
    lengths = robot.lengths
    box = rng.uniform(-lengths, 0.0, size=(400000, 3))
    ends = box + lengths
    keep = ((box[:, 2] >= box[:, 1]) & (box[:, 1] >= box[:, 0])
            & (ends[:, 2] <= ends[:, 1]) & (ends[:, 1] <= ends[:, 0]))
    reference = box[keep]
    assert len(reference) > 5000
    spread = reference.std(axis=0)
    np.testing.assert_allclose(samples[:, :3].mean(axis=0), reference.mean(axis=0),
                               atol=(4 * spread / math.sqrt(len(reference))).max() + 0.002)
    assert np.abs(samples[:, 3:].mean(axis=0)).max() < 0.06
    assert samples[:, 3:].min() >= -math.pi and samples[:, 3:].max() < math.pi


# Multistability -----------------------------------------------------------------------------


def multistable_configuration(robot: Robot, seed: int) -> tuple[np.ndarray, list]:
    rng = np.random.default_rng(seed)
    while True:
        q = robot.sample_joints(rng)
        stable = [result for result in robot.equilibria(q) if result.stable]
        if len(stable) >= 2:
            return q, stable


def test_warm_start_stays_on_another_stable_branch(robot: Robot) -> None:
    for seed in range(5):
        q, stable = multistable_configuration(robot, seed)
        other = stable[1]
        result = robot.forward(q, warm_start=other.base_torsion)
        assert not result.snapped
        np.testing.assert_allclose(result.base_torsion, other.base_torsion, atol=1e-8)
        assert result.energy > stable[0].energy
        # Small steps keep following that branch, not the minimum-energy one.
        step = np.array([0, 0, 0, math.radians(0.5), 0, 0])
        moved = robot.forward(robot.clip(q + step), warm_start=result.base_torsion)
        assert not moved.snapped
        assert np.linalg.norm(moved.position - result.position) < 2e-3


def test_rotation_sweep_shows_hysteresis_and_snaps(robot: Robot) -> None:
    # A long transmission and a twisting sweep of the inner tube wind it up until the branch
    # folds and the robot snaps.
    q = np.array([-0.40, -0.35, -0.005, 0.0, 0.0, 0.0])
    assert robot.is_valid(q)
    result = robot.forward(q)
    snaps = 0
    forward_tips = []
    for step in range(1, 145):
        q = q.copy()
        q[3] += math.radians(5)
        previous = result
        result = robot.forward(q, warm_start=previous.base_torsion)
        assert result.converged and result.stable
        if result.snapped:
            snaps += 1
            minimum = robot.forward(q)
            np.testing.assert_allclose(result.position, minimum.position, atol=1e-9)
        else:
            assert np.linalg.norm(result.base_torsion - previous.base_torsion) < 5.0
        forward_tips.append(result.position)
    assert snaps >= 1
    # Hysteresis: sweeping back does not retrace the same tips everywhere.
    backward_tips = []
    for step in range(1, 145):
        q = q.copy()
        q[3] -= math.radians(5)
        result = robot.forward(q, warm_start=result.base_torsion)
        backward_tips.append(result.position)
    retrace = np.linalg.norm(np.array(forward_tips[-2::-1]) - np.array(backward_tips[:-1]),
                             axis=1)
    assert retrace.max() > 1e-3


def test_invalid_warm_start_is_rejected(robot: Robot) -> None:
    with pytest.raises(ValueError, match="warm_start"):
        robot.forward(robot.home_joints, warm_start=[0.0, float("nan"), 0.0])
    with pytest.raises(ValueError, match="warm_start"):
        robot.forward(robot.home_joints, warm_start=[0.0, 1.0])


def test_move_equals_repeated_clip_and_continuation(robot: Robot) -> None:
    rng = np.random.default_rng(9)
    for _ in range(10):
        start = robot.forward(robot.sample_joints(rng))
        increment = rng.uniform(-1, 1, 6) * np.array([1e-3] * 3 + [math.radians(5)] * 3)
        moved, completed = robot.move(start, increment, 7)
        assert completed
        state = start
        snapped = False
        for _ in range(7):
            state = robot.forward(robot.clip(state.joints + increment),
                                  warm_start=state.base_torsion)
            snapped |= state.snapped
        np.testing.assert_allclose(moved.joints, state.joints, atol=1e-15)
        np.testing.assert_allclose(moved.position, state.position, atol=1e-12)
        assert moved.snapped == snapped
    with pytest.raises(InvalidJointsError):
        robot.move(start, [0.0] * 5)
    with pytest.raises(ValueError, match="substeps"):
        robot.move(start, np.zeros(6), 0)


def test_a_cold_compile_is_announced_at_once_and_a_cached_load_is_not() -> None:
    """A node's warm-up says that it compiles while it still does, and says nothing when the
    cached kernels load at once (stand-in robots: a compile that lasts until announced)."""
    import threading

    from ctr_core.kernels import CACHED_LOAD_S, COLD_COMPILE_NOTE, warm_up_announced

    class CompilingRobot:
        def __init__(self) -> None:
            self.announced = threading.Event()

        def warm_up(self) -> None:
            assert self.announced.wait(60.0), "no note while compiling"

    compiling = CompilingRobot()
    lines: list[str] = []
    warm_up_announced(compiling, lambda line: (lines.append(line), compiling.announced.set()))
    assert lines == [COLD_COMPILE_NOTE] and "about a minute" in lines[0]

    class CachedRobot:
        def warm_up(self) -> None:
            pass

    quiet: list[str] = []
    warm_up_announced(CachedRobot(), quiet.append)
    threading.Event().wait(CACHED_LOAD_S + 0.5)  # past the moment a note would come
    assert quiet == []
