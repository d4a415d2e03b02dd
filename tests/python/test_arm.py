"""exo.arm against Pinocchio: the committed fixture (crates/exo-core/tests/fixtures/arm_dh.json,
from gen_arm_dh.py) and live Pinocchio chains of 1 to 7 joints; IK round trips on random
reachable targets, and every failure case as a ValueError naming it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from exo import arm

FIXTURE = Path(__file__).resolve().parents[2] / "crates" / "exo-core" / "tests" / "fixtures" / "arm_dh.json"
UA, LA = 0.2817, 0.2689


@pytest.fixture(scope="module")
def chains() -> list[dict]:
    return json.loads(FIXTURE.read_text())["chains"]


def homogeneous(xyzquat: list[float]) -> np.ndarray:
    x, y, z, qx, qy, qz, qw = xyzquat
    r = np.array(
        [
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
        ]
    )
    h = np.eye(4)
    h[:3, :3] = r
    h[:3, 3] = [x, y, z]
    return h


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def test_forward_kinematics_matches_the_pinocchio_fixture(chains: list[dict]) -> None:
    assert {c["name"] for c in chains} >= {"de_leva_male", "equal_segments", "long_upper_arm", "general_6dof"}
    for c in chains:
        q = np.array([case["q"] for case in c["cases"]])
        want = np.array([[homogeneous(f) for f in case["frames"]] for case in c["cases"]])
        if "upper_arm" in c:
            model = arm.UpperLimbArm(c["upper_arm"], c["lower_arm"])
            np.testing.assert_allclose(model.chain.table, c["table"], atol=1e-12)
        else:
            model = arm.DhChain(c["table"])
        got = model.forward(q)
        assert got.shape == (len(q), len(c["table"]), 4, 4)
        np.testing.assert_allclose(got, want, atol=1e-9, err_msg=c["name"])
        # One configuration at a time gives the same frames, and end_frame the last of them.
        np.testing.assert_allclose(model.forward(q[0]), got[0], atol=0)
        np.testing.assert_allclose(model.end_frame(q), got[:, -1], atol=1e-15)
        assert model.end_frame(q[3]).shape == (4, 4)


def test_the_upper_limb_table_is_the_fixtures(chains: list[dict]) -> None:
    for c in chains[:3]:
        table = arm.upper_limb_table(upper_arm=c["upper_arm"], lower_arm=c["lower_arm"])
        np.testing.assert_allclose(table, c["table"], atol=1e-12)


def pinocchio_frames(table: np.ndarray, q: np.ndarray) -> np.ndarray:
    pin = pytest.importorskip("pinocchio")

    def rot(axis: str, t: float) -> np.ndarray:
        c, s = math.cos(t), math.sin(t)
        if axis == "z":
            return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])

    model = pin.Model()
    parent, placement, frames = 0, pin.SE3.Identity(), []
    for i, (off, d, a, alpha) in enumerate(table):
        joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i}")
        static = (
            pin.SE3(rot("z", off), np.zeros(3))
            * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
            * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0]))
            * pin.SE3(rot("x", alpha), np.zeros(3))
        )
        frames.append(model.addFrame(pin.Frame(f"dh{i}", joint, static, pin.FrameType.OP_FRAME)))
        parent, placement = joint, static
    data = model.createData()
    out = []
    for qk in q:
        pin.forwardKinematics(model, data, qk)
        pin.updateFramePlacements(model, data)
        out.append([data.oMf[f].homogeneous for f in frames])
    return np.array(out)


@pytest.mark.parametrize("n", range(1, arm.MAX_JOINTS + 1))
def test_random_dh_chains_of_every_supported_size_match_live_pinocchio(n: int) -> None:
    rng = np.random.default_rng(1000 + n)
    table = np.column_stack(
        [rng.uniform(-math.pi, math.pi, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.4, 0.4, n),
         rng.uniform(-math.pi, math.pi, n)]
    )
    q = rng.uniform(-math.pi, math.pi, (25, n))
    chain = arm.DhChain(table)
    assert chain.dof == n
    np.testing.assert_allclose(chain.forward(q), pinocchio_frames(table, q), atol=1e-12)


def test_dh_chain_refuses_bad_tables() -> None:
    row = [0.1, 0.0, 0.2, 0.3]
    with pytest.raises(ValueError, match="1 to 7 rows, got 8"):
        arm.DhChain([row] * 8)
    with pytest.raises(ValueError, match="1 to 7 rows, got 0"):
        arm.DhChain(np.zeros((0, 4)))
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        arm.DhChain([[0.1, 0.0, 0.2]])
    with pytest.raises(ValueError, match="joint 2: alpha is not finite"):
        arm.DhChain([row, [0.0, 0.0, 0.1, math.nan]])
    with pytest.raises(ValueError, match=r"joint 1: \|d\|"):
        arm.DhChain([[0.0, 2000.0, 0.1, 0.0]])
    chain = arm.DhChain([row, row])
    with pytest.raises(ValueError, match=r"q must have shape \(2,\) or \(m, 2\)"):
        chain.forward([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"row 1: q\[0\] is not finite"):
        chain.forward([[0.0, 0.0], [math.nan, 0.0]])


def random_configurations(rng: np.random.Generator, m: int, limits=arm.THETA2_LIMITS_PAPER) -> np.ndarray:
    q = np.column_stack(
        [
            rng.uniform(-math.pi, math.pi, m),
            rng.uniform(limits[0] * 0.99, limits[1] * 0.99, m),
            rng.uniform(-math.pi, math.pi, m),
            # theta_4 = acos(...) lies in [0, pi]; away from the folded and stretched ends.
            rng.uniform(0.05, math.pi - 0.05, m),
        ]
    )
    return q


def test_wrist_is_the_translation_of_frame_4() -> None:
    model = arm.UpperLimbArm(UA, LA)
    q = random_configurations(np.random.default_rng(1), 50)
    np.testing.assert_allclose(model.wrist(q), model.forward(q)[:, 3, :3, 3], atol=0)
    assert model.wrist(q[0]).shape == (3,)
    # By hand: the hanging straight arm, then a right-angle elbow with the upper arm forward.
    np.testing.assert_allclose(model.wrist([0, 0, 0, 0]), [UA + LA, 0, 0], atol=1e-15)
    np.testing.assert_allclose(model.wrist([0, 0, math.pi / 2, math.pi / 2]), [-LA, 0, UA], atol=1e-15)


@pytest.mark.parametrize("lengths", [(UA, LA), (0.25, 0.25), (0.33, 0.21)])
def test_inverse_kinematics_round_trips_on_random_reachable_targets(lengths: tuple[float, float]) -> None:
    model = arm.UpperLimbArm(*lengths)
    rng = np.random.default_rng(7)
    q = random_configurations(rng, 200)
    target = model.wrist(q)

    both = model.inverse_all(target, theta2=q[:, 1])
    assert both.shape == (200, 2, 4)
    for b in range(2):
        np.testing.assert_allclose(model.wrist(both[:, b]), target, atol=1e-9)
        np.testing.assert_allclose(both[:, b, 1], q[:, 1], atol=0)
    # One of the two is the configuration the target came from.
    err = np.abs(wrap(both - q[:, None, :])).max(axis=2)
    assert err.min(axis=1).max() < 1e-7

    # The nearest solution to the true theta_3 is the true configuration.
    nearest = model.inverse_nearest(target, theta2=q[:, 1], theta3_reference=q[:, 2])
    np.testing.assert_allclose(wrap(nearest - q), 0.0, atol=1e-7)

    for b, name in enumerate(["lowered", "raised"]):
        got = model.inverse(target, theta2=q[:, 1], branch=name)
        np.testing.assert_allclose(got, both[:, b], atol=0)
        # Row by row gives the same answer as the batch.
        np.testing.assert_allclose(model.inverse(target[5], theta2=float(q[5, 1]), branch=name), got[5], atol=0)
    lowered, raised = both[:, 0], both[:, 1]
    phi = np.arctan2(lengths[1] * np.sin(q[:, 3]), lengths[0] + lengths[1] * np.cos(q[:, 3]))
    assert np.all(np.cos(lowered[:, 2] + phi) >= -1e-9)
    assert np.all(np.cos(raised[:, 2] + phi) <= 1e-9)


def test_inverse_broadcasts_a_scalar_theta2_and_checks_batch_lengths() -> None:
    model = arm.UpperLimbArm(UA, LA)
    q = random_configurations(np.random.default_rng(3), 10)
    q[:, 1] = 0.2
    target = model.wrist(q)
    got = model.inverse(target, theta2=0.2)
    assert got.shape == (10, 4)
    np.testing.assert_allclose(model.wrist(got), target, atol=1e-9)
    one = model.inverse_all(target[0], theta2=0.2)
    assert one.shape == (2, 4)
    with pytest.raises(ValueError, match="theta2 has 3 rows, other arguments have 10"):
        model.inverse(target, theta2=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="branch must be 'lowered' or 'raised'"):
        model.inverse(target[0], theta2=0.2, branch="elbow_up")


def test_every_failure_is_a_value_error_naming_its_case() -> None:
    model = arm.UpperLimbArm(UA, LA)
    cases = [
        ([UA + LA + 0.01, 0.0, 0.0], 0.0, r"^unreachable: the target is .* outside the arm's reach"),
        ([0.01, 0.0, 0.0], 0.0, r"^unreachable: "),  # inside the hole |UA - LA|
        ([0.1, 0.0, 0.4], 1.0, r"^unreachable with this theta2: "),
        ([0.3, 0.1, 0.0], 1.2, r"^theta2 out of range: theta_2 = 1.2 rad is outside its range"),
        ([0.0, 0.0, 0.4], 0.0, r"^singular target: the target is on the abduction axis"),
        ([math.nan, 0.0, 0.3], 0.0, r"^not finite: target\[0\]"),
        ([0.3, 0.1, 0.0], math.inf, r"^not finite: theta2"),
    ]
    for target, theta2, pattern in cases:
        for call in (
            lambda: model.inverse(target, theta2=theta2),
            lambda: model.inverse_all(target, theta2=theta2),
            lambda: model.inverse_nearest(target, theta2=theta2, theta3_reference=0.0),
        ):
            with pytest.raises(ValueError, match=pattern):
                call()
    with pytest.raises(ValueError, match=r"^not finite: theta3_reference"):
        model.inverse_nearest([0.3, 0.1, 0.0], theta2=0.0, theta3_reference=math.nan)
    # A batch names the row.
    good = model.wrist([0.3, 0.1, 0.5, 1.0])
    with pytest.raises(ValueError, match=r"^row 1: unreachable: "):
        model.inverse([good, [2.0, 0.0, 0.0], good], theta2=0.1)

    # The shoulder centre is reachable only with equal segments, and is singular there.
    equal = arm.UpperLimbArm(0.25, 0.25)
    with pytest.raises(ValueError, match=r"^singular target: the target is at the shoulder centre"):
        equal.inverse([0.0, 0.0, 0.0], theta2=0.0)
    # cos(theta_2) = 0 is reachable only with limits wider than the paper's.
    wide = arm.UpperLimbArm(UA, LA, theta2_limits=(-math.pi, math.pi))
    assert wide.theta2_limits == (-math.pi, math.pi)
    with pytest.raises(ValueError, match=r"^singular theta2: .*cos\(theta_2\) = 0"):
        wide.inverse([0.3, 0.1, 0.0], theta2=math.pi / 2)


def test_construction_is_validated() -> None:
    assert arm.UpperLimbArm(UA, LA).theta2_limits == arm.THETA2_LIMITS_PAPER
    assert arm.THETA2_LIMITS_PAPER == pytest.approx((-math.radians(60), math.radians(60)), abs=1e-15)
    for ua, la, pattern in [(0.0, LA, "upper_arm length"), (UA, 28.0, "lower_arm length"), (math.nan, LA, "upper_arm")]:
        with pytest.raises(ValueError, match=pattern):
            arm.UpperLimbArm(ua, la)
    for limits in [(0.5, -0.5), (-4.0, 0.0), (math.nan, 0.0)]:
        with pytest.raises(ValueError, match="invalid theta2 limits"):
            arm.UpperLimbArm(UA, LA, theta2_limits=limits)
    with pytest.raises(TypeError):
        arm.UpperLimbArm(UA, LA, (-1.0, 1.0))  # keyword-only
    with pytest.raises(ValueError, match="not finite"):
        arm.UpperLimbArm(UA, LA).forward([0.0, math.inf, 0.0, 0.0])
