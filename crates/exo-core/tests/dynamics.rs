//! Rigid-body dynamics against Pinocchio (`fixtures/dynamics_pinocchio.json`, written by
//! `fixtures/gen_dynamics.py`), against itself (two forward-dynamics paths, RNEA vs CRBA vs
//! ABA, RNEA vs the generalized gravity of eq 3), and the hot path's allocation count.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use exo_core::dynamics::{DynamicsData, DynamicsError};
use exo_core::kinematics::KinematicsData;
use exo_core::model::LegModel;
use exo_core::scaling::{SubjectBody, scale_urdf};
use nalgebra::{DMatrix, Vector3};
use proptest::prelude::*;
use serde::Deserialize;

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

/// The scaled subjects of the fixture: (height m, mass kg, file beside the generator).
const SUBJECTS: [(f64, f64, &str); 2] =
    [(1.60, 55.0, "lower_limb_1.60m_55kg.urdf"), (1.92, 98.0, "lower_limb_1.92m_98kg.urdf")];

fn own_fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(relative)
}

#[derive(Debug, Deserialize)]
struct Subject {
    height_m: f64,
    mass_kg: f64,
}

#[derive(Debug, Deserialize)]
struct Case {
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    tau: Vec<f64>,
    gravity_base: [f64; 3],
    mass_matrix: Vec<Vec<f64>>,
    rnea: Vec<f64>,
    aba: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct FixtureModel {
    name: String,
    urdf: String,
    joint_names: Vec<String>,
    subject: Option<Subject>,
    cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
struct Fixture {
    models: Vec<FixtureModel>,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(own_fixture("dynamics_pinocchio.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// A scaled subject as exo's scaling makes it now (not the committed file: see
/// `scaled_fixtures_are_what_scaling_makes`).
fn scaled(height_m: f64, mass_kg: f64) -> LegModel {
    let text = scale_urdf(&common::template_urdf(), &SubjectBody::new(height_m, mass_kg)).unwrap();
    LegModel::from_urdf_str(&text).unwrap()
}

fn template() -> &'static LegModel {
    static MODEL: OnceLock<LegModel> = OnceLock::new();
    MODEL.get_or_init(common::template_model)
}

fn mixed() -> &'static LegModel {
    static MODEL: OnceLock<LegModel> = OnceLock::new();
    MODEL.get_or_init(|| LegModel::from_urdf_file(own_fixture("mixed_joints.urdf")).unwrap())
}

/// `perm[k]` is the model's index of the fixture's joint k.
fn permutation(model: &LegModel, names: &[String]) -> Vec<usize> {
    assert_eq!(names.len(), model.nq());
    names.iter().map(|n| model.joint_index(n).unwrap()).collect()
}

fn to_model(perm: &[usize], values: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; perm.len()];
    for (k, v) in values.iter().enumerate() {
        out[perm[k]] = *v;
    }
    out
}

#[test]
fn mass_matrix_inverse_and_forward_dynamics_match_pinocchio_to_1e_9() {
    let fixture = fixture();
    let names: Vec<&str> = fixture.models.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["lower_limb", "lower_limb_1.60m_55kg", "lower_limb_1.92m_98kg", "mixed_joints"]);
    for entry in &fixture.models {
        let model = match (&entry.subject, entry.name.as_str()) {
            (Some(s), _) => scaled(s.height_m, s.mass_kg),
            (None, "lower_limb") => template().clone(),
            (None, _) => LegModel::from_urdf_file(repo_path(&entry.urdf)).unwrap(),
        };
        let n = model.nq();
        let perm = permutation(&model, &entry.joint_names);
        let mut data = DynamicsData::new(&model);
        assert_eq!(entry.cases.len(), 40);
        let (mut worst_m, mut worst_tau, mut worst_a, mut worst_chol) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        for (k, case) in entry.cases.iter().enumerate() {
            let (q, v, a, tau) = (
                to_model(&perm, &case.q),
                to_model(&perm, &case.v),
                to_model(&perm, &case.a),
                to_model(&perm, &case.tau),
            );
            let g = Vector3::from(case.gravity_base);
            let m = model.mass_matrix(&mut data, &q).unwrap().clone();
            for (r, row) in case.mass_matrix.iter().enumerate() {
                for (c, want) in row.iter().enumerate() {
                    let err = (m[(perm[r], perm[c])] - want).abs();
                    worst_m = worst_m.max(err);
                    assert!(
                        err < 1e-9,
                        "{} case {k}: M[{r},{c}] {} vs pinocchio {want}",
                        entry.name,
                        m[(perm[r], perm[c])]
                    );
                }
            }
            let mut out = vec![0.0; n];
            model.inverse_dynamics(&mut data, &q, &v, &a, &g, &mut out).unwrap();
            for (j, want) in to_model(&perm, &case.rnea).iter().enumerate() {
                let err = (out[j] - want).abs();
                worst_tau = worst_tau.max(err);
                assert!(err < 1e-9, "{} case {k}: rnea[{j}] {} vs pinocchio {want}", entry.name, out[j]);
            }
            let want_a = to_model(&perm, &case.aba);
            model.forward_dynamics(&mut data, &q, &v, &tau, &g, &mut out).unwrap();
            for (j, want) in want_a.iter().enumerate() {
                let err = (out[j] - want).abs();
                worst_a = worst_a.max(err);
                assert!(err < 1e-9, "{} case {k}: aba[{j}] {} vs pinocchio {want}", entry.name, out[j]);
            }
            model.forward_dynamics_cholesky(&mut data, &q, &v, &tau, &g, &mut out).unwrap();
            for (j, want) in want_a.iter().enumerate() {
                let err = (out[j] - want).abs();
                worst_chol = worst_chol.max(err);
                assert!(err < 1e-9, "{} case {k}: crba+cholesky a[{j}] {} vs pinocchio {want}", entry.name, out[j]);
            }
        }
        eprintln!(
            "{}: max |exo - pinocchio| over 40 cases: M {worst_m:.2e}, rnea {worst_tau:.2e}, aba {worst_a:.2e}, crba+cholesky {worst_chol:.2e}",
            entry.name
        );
    }
}

/// The committed scaled URDFs (Pinocchio's input) are what `scaling.rs` makes: the compiled
/// models agree to 1e-12. `EXO_WRITE_SCALED_FIXTURES=1` rewrites them first.
#[test]
fn scaled_fixtures_are_what_scaling_makes() {
    for (height, mass, file) in SUBJECTS {
        let text = scale_urdf(&common::template_urdf(), &SubjectBody::new(height, mass)).unwrap();
        if std::env::var_os("EXO_WRITE_SCALED_FIXTURES").is_some() {
            std::fs::write(own_fixture(file), &text).unwrap();
        }
        let fresh = LegModel::from_urdf_str(&text).unwrap();
        let committed = LegModel::from_urdf_file(own_fixture(file)).unwrap();
        assert_eq!(fresh.nq(), committed.nq());
        for (a, b) in fresh.joints().iter().zip(committed.joints()) {
            assert_eq!((&a.name, a.kind, a.parent), (&b.name, b.kind, b.parent));
            let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
            let pa = a.placement.to_homogeneous();
            let pb = b.placement.to_homogeneous();
            assert!(pa.iter().zip(pb.iter()).all(|(x, y)| close(*x, *y)), "{file}: {} placement", a.name);
            assert!((a.axis.into_inner() - b.axis.into_inner()).amax() < 1e-12);
            assert!(close(a.body.mass, b.body.mass), "{file}: {} mass", a.name);
            assert!((a.body.com - b.body.com).amax() < 1e-12, "{file}: {} com", a.name);
            assert!((a.body.inertia - b.body.inertia).amax() < 1e-12, "{file}: {} inertia", a.name);
        }
    }
    // Scaling did something: the heavier, taller subject's mass matrix is larger.
    let q = [0.3; 5];
    let mut small = DynamicsData::new(template());
    let mut large = DynamicsData::new(template());
    let m_small = scaled(1.60, 55.0).mass_matrix(&mut small, &q).unwrap().clone();
    let m_large = scaled(1.92, 98.0).mass_matrix(&mut large, &q).unwrap().clone();
    assert!((0..5).all(|i| m_large[(i, i)] > m_small[(i, i)]), "{m_small} vs {m_large}");
}

/// Two revolute joints; the second carries a link without mass.
const MASSLESS_LEAF: &str = r#"<robot name="r">
      <link name="base"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
        <origin xyz="0 0 -0.5"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="a"><inertial><origin xyz="0 0 -0.25"/><mass value="2"/>
        <inertia ixx="0.1" iyy="0.1" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 0 -0.5"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="b"/>
    </robot>"#;

#[test]
fn bad_inputs_are_errors_with_names() {
    let model = template();
    let mut data = DynamicsData::new(model);
    let (z, g) = ([0.0; 5], Vector3::new(0.0, 0.0, -9.81));
    let mut out = [0.0; 5];
    let err = model.mass_matrix(&mut data, &[0.0; 4]).unwrap_err();
    assert_eq!(err.to_string(), "q has length 4, the model needs 5");
    let err = model.inverse_dynamics(&mut data, &z, &[0.0, 0.0, f64::NAN, 0.0, 0.0], &z, &g, &mut out).unwrap_err();
    assert!(matches!(err, DynamicsError::NonFinite { what: "v", index: 2, value } if value.is_nan()), "{err}");
    assert_eq!(err.to_string(), "v[2] is not finite (NaN)");
    let err = model.inverse_dynamics(&mut data, &z, &z, &z, &g, &mut [0.0; 6]).unwrap_err();
    assert_eq!(err.to_string(), "tau has length 6, the model needs 5");
    let err = model.bias_forces(&mut data, &z, &z, &Vector3::new(0.0, f64::INFINITY, 0.0), &mut out).unwrap_err();
    assert_eq!(err.to_string(), "gravity_base[1] is not finite (inf)");
    let err =
        model.forward_dynamics(&mut data, &z, &z, &[0.0, 0.0, 0.0, 0.0, f64::NEG_INFINITY], &g, &mut out).unwrap_err();
    assert_eq!(err.to_string(), "tau[4] is not finite (-inf)");
    let err = model.forward_dynamics_cholesky(&mut data, &z, &z, &z, &g, &mut [0.0; 3]).unwrap_err();
    assert_eq!(err.to_string(), "a has length 3, the model needs 5");
    // Data made for a model with another number of joints.
    let mut other = DynamicsData::new(&LegModel::from_urdf_str(MASSLESS_LEAF).unwrap());
    let err = model.mass_matrix(&mut other, &z).unwrap_err();
    assert_eq!(err, DynamicsError::DataMismatch { got: 2, expected: 5 });
    // Finite but absurd velocities overflow; the error says so instead of returning inf.
    let err = model.inverse_dynamics(&mut data, &z, &[1e200; 5], &z, &g, &mut out).unwrap_err();
    assert!(matches!(err, DynamicsError::NonFiniteResult { what: "tau", .. }), "{err}");
}

/// A massless body at the end of a chain: M is singular, so forward dynamics is an error on
/// both paths, naming the joint; the mass matrix itself is still computed.
#[test]
fn a_massless_leaf_is_a_singular_error() {
    let model = LegModel::from_urdf_str(MASSLESS_LEAF).unwrap();
    let mut data = DynamicsData::new(&model);
    let g = Vector3::new(0.0, 0.0, -9.81);
    let m = model.mass_matrix(&mut data, &[0.2, 0.1]).unwrap();
    assert!(m[(0, 0)] > 0.0 && m[(1, 1)] == 0.0, "{m}");
    let mut a = [0.0; 2];
    let err = model.forward_dynamics(&mut data, &[0.2, 0.1], &[0.0; 2], &[1.0; 2], &g, &mut a).unwrap_err();
    assert!(matches!(err, DynamicsError::Singular { joint: 1, .. }), "{err}");
    let err = model.forward_dynamics_cholesky(&mut data, &[0.2, 0.1], &[0.0; 2], &[1.0; 2], &g, &mut a).unwrap_err();
    assert!(matches!(err, DynamicsError::Singular { joint: 1, .. }), "{err}");
    assert!(err.to_string().starts_with("joint 1 moves no inertia along its axis"), "{err}");
}

#[test]
fn ten_thousand_dynamics_evaluations_allocate_nothing() {
    let model = template();
    let mut data = DynamicsData::new(model);
    let (mut q, mut v, mut acc) = ([0.0; 5], [0.0; 5], [0.0; 5]);
    let (mut tau, mut out) = ([0.0; 5], [0.0; 5]);
    let mut sum = 0.0;
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            for i in 0..5 {
                let w = (i + 1) as f64;
                q[i] = 0.5 * (t * w).sin();
                v[i] = 2.0 * (t * w).cos();
                acc[i] = 5.0 * (0.7 * t * w).sin();
            }
            let g = Vector3::new(0.3 * t.cos(), 0.1, -9.8);
            sum += model.mass_matrix(&mut data, &q).unwrap()[(0, 0)];
            model.inverse_dynamics(&mut data, &q, &v, &acc, &g, &mut tau).unwrap();
            model.bias_forces(&mut data, &q, &v, &g, &mut out).unwrap();
            model.forward_dynamics(&mut data, &q, &v, &tau, &g, &mut out).unwrap();
            sum += out[0];
            model.forward_dynamics_cholesky(&mut data, &q, &v, &tau, &g, &mut out).unwrap();
            sum += out[4];
            // The error paths allocate nothing either.
            assert!(model.forward_dynamics(&mut data, &q, &[f64::NAN; 5], &tau, &g, &mut out).is_err());
            assert!(model.inverse_dynamics(&mut data, &q, &[1e200; 5], &acc, &g, &mut out).is_err());
        }
    });
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "dynamics allocated {allocations} times in 10,000 evaluations");
}

fn vector(n: usize, range: std::ops::Range<f64>) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(range, n)
}

fn gravity() -> impl Strategy<Value = Vector3<f64>> {
    (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn models() -> impl Strategy<Value = &'static LegModel> {
    prop::sample::select(vec![template(), mixed()])
}

/// |x - y| within `tol` of the larger of 1 and |y|.
fn near(x: f64, y: f64, tol: f64) -> bool {
    (x - y).abs() <= tol * y.abs().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// RNEA at rest is the generalized gravity of eq 3 (`gravity_torque`), same convention.
    #[test]
    fn inverse_dynamics_at_rest_is_gravity_torque(model in models(), q in vector(5, -2.5..2.5), g in gravity()) {
        let mut data = DynamicsData::new(model);
        let mut kin = KinematicsData::new(model);
        let (mut tau, mut want) = ([0.0; 5], [0.0; 5]);
        model.inverse_dynamics(&mut data, &q, &[0.0; 5], &[0.0; 5], &g, &mut tau).unwrap();
        model.forward_kinematics(&mut kin, &q).unwrap();
        model.gravity_torque(&mut kin, &g, &mut want).unwrap();
        for i in 0..5 {
            prop_assert!((tau[i] - want[i]).abs() < 1e-12, "joint {i}: rnea {} vs gravity_torque {}", tau[i], want[i]);
        }
    }

    /// M is exactly symmetric and positive definite; its columns are RNEA's response to unit
    /// accelerations without gravity or velocity; RNEA = M a + b.
    #[test]
    fn mass_matrix_is_symmetric_positive_definite_and_agrees_with_rnea(
        model in models(), q in vector(5, -2.5..2.5), v in vector(5, -3.0..3.0), a in vector(5, -10.0..10.0), g in gravity(),
    ) {
        let mut data = DynamicsData::new(model);
        let m: DMatrix<f64> = model.mass_matrix(&mut data, &q).unwrap().clone();
        prop_assert_eq!(&m, &m.transpose());
        let eigen = m.clone().symmetric_eigen();
        prop_assert!(eigen.eigenvalues.min() > 0.0, "eigenvalues {}", eigen.eigenvalues);
        let zero = Vector3::zeros();
        let mut col = [0.0; 5];
        for j in 0..5 {
            let mut e = [0.0; 5];
            e[j] = 1.0;
            model.inverse_dynamics(&mut data, &q, &[0.0; 5], &e, &zero, &mut col).unwrap();
            for i in 0..5 {
                prop_assert!((m[(i, j)] - col[i]).abs() < 1e-12, "M[{i},{j}] {} vs rnea {}", m[(i, j)], col[i]);
            }
        }
        let (mut tau, mut b) = ([0.0; 5], [0.0; 5]);
        model.inverse_dynamics(&mut data, &q, &v, &a, &g, &mut tau).unwrap();
        model.bias_forces(&mut data, &q, &v, &g, &mut b).unwrap();
        let ma = &m * DMatrix::from_column_slice(5, 1, &a);
        for i in 0..5 {
            prop_assert!(near(ma[i] + b[i], tau[i], 1e-12), "joint {i}: M a + b {} vs rnea {}", ma[i] + b[i], tau[i]);
        }
    }

    /// Forward dynamics inverts inverse dynamics, on both paths.
    #[test]
    fn forward_dynamics_inverts_inverse_dynamics(
        model in models(), q in vector(5, -2.5..2.5), v in vector(5, -3.0..3.0), a in vector(5, -10.0..10.0), g in gravity(),
    ) {
        let mut data = DynamicsData::new(model);
        let (mut tau, mut aba, mut chol) = ([0.0; 5], [0.0; 5], [0.0; 5]);
        model.inverse_dynamics(&mut data, &q, &v, &a, &g, &mut tau).unwrap();
        model.forward_dynamics(&mut data, &q, &v, &tau, &g, &mut aba).unwrap();
        model.forward_dynamics_cholesky(&mut data, &q, &v, &tau, &g, &mut chol).unwrap();
        for i in 0..5 {
            prop_assert!(near(aba[i], a[i], 1e-9), "joint {i}: aba {} vs a {}", aba[i], a[i]);
            prop_assert!(near(chol[i], a[i], 1e-9), "joint {i}: crba+cholesky {} vs a {}", chol[i], a[i]);
        }
    }
}
