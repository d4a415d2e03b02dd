"""exo.LegModel against Pinocchio: the shipped reference cases, and Pinocchio itself on random
configurations (the `pin` wheel is the independent oracle)."""

from __future__ import annotations

import numpy as np
import pytest

import exo

pin = pytest.importorskip("pinocchio")


def reorder(model: exo.LegModel, names: list[str], values) -> np.ndarray:
    out = np.zeros(model.nq)
    for name, v in zip(names, values):
        out[model.joint_names.index(name)] = v
    return out


def test_reference_cases_agree_to_1e_9(template_urdf, pinocchio_cases):
    model = exo.LegModel.from_urdf(str(template_urdf))
    assert model.joint_names == ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"]
    for case in pinocchio_cases:
        q = reorder(model, case["joint_names"], case["q"])
        g = np.asarray(case["gravity_base"])
        got_g = model.gravity_torque(q, g)
        got = model.joint_torques(q, g, case["wrench_front"], case["wrench_rear"])
        np.testing.assert_allclose(got_g, reorder(model, case["joint_names"], case["tau_gravity"]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(got, reorder(model, case["joint_names"], case["tau"]), rtol=0, atol=1e-9)


def test_batches_equal_rows(template_urdf, pinocchio_cases):
    model = exo.LegModel.from_urdf(template_urdf)
    q = np.array([reorder(model, c["joint_names"], c["q"]) for c in pinocchio_cases])
    g = np.array([c["gravity_base"] for c in pinocchio_cases])
    wf = np.array([c["wrench_front"] for c in pinocchio_cases])
    wr = np.array([c["wrench_rear"] for c in pinocchio_cases])
    batch = model.joint_torques(q, g, wf, wr)
    assert batch.shape == (len(pinocchio_cases), 5)
    for k in range(len(q)):
        np.testing.assert_array_equal(batch[k], model.joint_torques(q[k], g[k], wf[k], wr[k]))
    # A single gravity vector broadcasts over the batch.
    np.testing.assert_array_equal(model.gravity_torque(q, g[0])[3], model.gravity_torque(q[3], g[0]))


class Pinocchio:
    """Pinocchio's own computation under the DESIGN.md convention (thigh as fixed base)."""

    def __init__(self, urdf_path):
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        self.names = [self.model.names[i] for i in range(1, self.model.njoints)]

    def torques(self, q, g, wf, wr):
        self.model.gravity.linear = np.asarray(g, dtype=float)
        tau = pin.computeGeneralizedGravity(self.model, self.data, q).copy()
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        for frame, w in (("ft_front", wf), ("ft_rear", wr)):
            fid = self.model.getFrameId(frame)
            jac = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL)
            tau -= jac.T @ np.asarray(w)
        return tau

    def jacobian(self, frame, q):
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.model.getFrameId(frame), pin.ReferenceFrame.LOCAL)


def test_random_configurations_agree_with_pinocchio(template_urdf):
    model = exo.LegModel.from_urdf(template_urdf)
    ref = Pinocchio(template_urdf)
    assert ref.names == model.joint_names
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-2.5, 2.5, 5)
        g = rng.normal(size=3) * 5
        wf, wr = rng.normal(size=6) * 200, rng.normal(size=6) * 200
        np.testing.assert_allclose(model.joint_torques(q, g, wf, wr), ref.torques(q, g, wf, wr), rtol=0, atol=1e-9)
        for frame in ("ft_front", "ft_rear", "calf", "knee_device"):
            np.testing.assert_allclose(model.jacobian(frame, q), ref.jacobian(frame, q), rtol=0, atol=1e-12)


def test_frame_placement_agrees_with_pinocchio(template_urdf):
    model = exo.LegModel.from_urdf(template_urdf)
    ref = Pinocchio(template_urdf)
    q = np.array([0.7, -0.1, 0.3, 0.05, -0.2])
    pin.framesForwardKinematics(ref.model, ref.data, q)
    for frame in ("ft_front", "ft_rear", "shoe_front", "knee_device"):
        want = ref.data.oMf[ref.model.getFrameId(frame)].homogeneous
        np.testing.assert_allclose(model.frame_placement(frame, q), want, atol=1e-12)


def test_knee_state_follows_eqs_3_to_6(template_urdf):
    model = exo.LegModel.from_urdf(template_urdf)
    q = np.array([-1.2, 0.02, 0.3, 0.0, 0.1])  # knee flexed 1.2 rad: the template's axis is (0, -1, 0)
    g = np.array([-6.0, 0.0, -7.7])
    wf = np.array([5.0, 0.0, 150.0, 0.0, 0.5, 0.0])
    wr = np.array([-5.0, 0.0, 300.0, 0.0, -0.3, 0.0])
    s = model.knee_state(q, g, wf, wr, cable_force=80.0)
    tau = model.joint_torques(q, g, wf, wr)
    assert s.flexion == pytest.approx(1.2)
    assert s.tau_kf == pytest.approx(tau[0], abs=1e-12)  # extension moment = joint torque about (0, -1, 0)
    la = np.polyval([-2.271e-12, 1.096e-9, -2.462e-7, 2.870e-5, -1.012e-3, 0.074], np.degrees(1.2))
    assert s.moment_arm == pytest.approx(la, rel=1e-12)
    assert s.tau_d == pytest.approx(80.0 * la, rel=1e-12)
    assert s.tau_hat == pytest.approx(tau[0] - 80.0 * la, rel=1e-12)


def test_bad_inputs_raise_with_the_rust_message(template_urdf, tmp_path):
    with pytest.raises(OSError, match="cannot read URDF file"):
        exo.LegModel.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text(template_urdf.read_text().replace('type="revolute"', 'type="floating"', 1))
    with pytest.raises(ValueError, match="joint 'knee_sagittal' has type 'floating', which is not supported"):
        exo.LegModel.from_urdf(bad)
    with pytest.raises(ValueError, match="unknown frame 'toe'"):
        exo.LegModel.from_urdf(template_urdf, front_frame="toe")
    model = exo.LegModel.from_urdf(template_urdf)
    with pytest.raises(ValueError, match=r"q must have shape \(5,\) or \(m, 5\), got \[4\]"):
        model.gravity_torque(np.zeros(4), [0, 0, -9.81])
    with pytest.raises(ValueError, match=r"q\[2\] is not finite \(NaN\)"):
        model.gravity_torque([0, 0, np.nan, 0, 0], [0, 0, -9.81])
    with pytest.raises(ValueError, match=r"wrench_rear\[0\]|wrench\[0\] is not finite"):
        model.joint_torques(np.zeros(5), [0, 0, -9.81], np.zeros(6), [np.inf, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="has 3 rows, other arguments have 4"):
        model.joint_torques(np.zeros((4, 5)), np.zeros((3, 3)), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="cable_force must be finite"):
        model.knee_state(np.zeros(5), [0, 0, -9.81], np.zeros(6), np.zeros(6), cable_force=float("nan"))


@pytest.mark.parametrize("height,mass", [(1.89, 90.0), (1.74, 72.0), (1.76, 70.0), (1.55, 50.0)])
def test_scaled_subjects_agree_with_pinocchio(template_urdf, tmp_path, height, mass):
    """Scaling is checked in Rust against de Leva's tables; here the scaled URDF's dynamics are
    checked against Pinocchio loading the very same file."""
    scaled = tmp_path / "subject.urdf"
    scaled.write_text(exo.scale_urdf(template_urdf.read_text(), height=height, mass=mass))
    model = exo.LegModel.from_urdf(scaled)
    ref = Pinocchio(scaled)
    assert model.moving_mass == pytest.approx(sum(i.mass for i in ref.model.inertias), rel=1e-12)
    rng = np.random.default_rng(int(height * 100))
    for _ in range(50):
        q = rng.uniform(-2.0, 2.0, 5)
        g = rng.normal(size=3) * 5
        wf, wr = rng.normal(size=6) * 300, rng.normal(size=6) * 300
        np.testing.assert_allclose(model.joint_torques(q, g, wf, wr), ref.torques(q, g, wf, wr), rtol=0, atol=1e-9)


def test_scale_urdf_refuses_bad_bodies(template_urdf):
    with pytest.raises(ValueError, match=r"height_m = 0.5 is outside"):
        exo.scale_urdf(template_urdf.read_text(), height=0.5, mass=70.0)
    with pytest.raises(ValueError, match=r"mass_kg = nan|mass_kg = NaN"):
        exo.scale_urdf(template_urdf.read_text(), height=1.8, mass=float("nan"))


def _pin_model(template_urdf, gravity):
    pm = pin.buildModelFromUrdf(str(template_urdf))
    pm.gravity.linear = np.asarray(gravity, dtype=float)
    return pm, pm.createData()


def test_dynamics_agree_with_pinocchio_crba_rnea_aba(template_urdf):
    model = exo.LegModel.from_urdf(template_urdf)
    g = np.array([0.3, -9.6, 1.2])
    pm, pd = _pin_model(template_urdf, g)
    # Pinocchio's q order by joint name; exo's joint_names order for exo.
    pin_names = [pm.names[i] for i in range(1, pm.njoints)]
    perm = [pin_names.index(name) for name in model.joint_names]
    rng = np.random.default_rng(7)
    for _ in range(50):
        q, v, a = (rng.uniform(-1.0, 1.0, model.nq) for _ in range(3))
        qp, vp, ap = (np.zeros(model.nq) for _ in range(3))
        qp[perm], vp[perm], ap[perm] = q, v, a
        m_pin = pin.crba(pm, pd, qp)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        np.testing.assert_allclose(model.mass_matrix(q), m_pin[np.ix_(perm, perm)], rtol=0, atol=1e-9)
        tau = model.inverse_dynamics(q, v, a, g)
        np.testing.assert_allclose(tau, pin.rnea(pm, pd, qp, vp, ap)[perm], rtol=0, atol=1e-9)
        taup = np.zeros(model.nq)
        taup[perm] = tau
        np.testing.assert_allclose(model.forward_dynamics(q, v, tau, g), pin.aba(pm, pd, qp, vp, taup)[perm], rtol=0, atol=1e-8)
    # At rest, inverse dynamics is the gravity torque.
    q = rng.uniform(-1.0, 1.0, model.nq)
    zero = np.zeros(model.nq)
    np.testing.assert_allclose(model.inverse_dynamics(q, zero, zero, g), model.gravity_torque(q, g), rtol=0, atol=1e-12)
    # Batches are rows.
    qs = rng.uniform(-1.0, 1.0, (4, model.nq))
    batch = model.inverse_dynamics(qs, zero, zero, g)
    assert batch.shape == (4, model.nq)
    with pytest.raises(ValueError, match="finite|NaN|non-finite"):
        model.forward_dynamics(np.full(model.nq, np.nan), zero, zero, g)
