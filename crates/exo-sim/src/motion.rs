//! The motions of the MFAC paper's experiments as quasi-static posture trajectories:
//!
//! - training patterns of Sec. III-A, each repeated ten times: M1 stand to squat; M2 lift a
//!   15 kg load from the ground to a desk at the side; M3 the same at the front; M4 step onto
//!   stairs of different heights;
//! - the experiments of Sec. III-C: a static squat held until told to stop; the periodic squat
//!   (3 s held at the squat, 3 s standing, eight cycles); stair stepping onto a brick (3 s held,
//!   2 s rest, eight cycles).
//!
//! A motion is a list of key postures joined by minimum-jerk blends (`10 s^3 - 15 s^4 + 6 s^5`),
//! so every quantity and its rate are smooth. Each repetition varies (depth, timing, balance)
//! by a seeded amount, as a person never repeats a movement exactly. Every plan starts with
//! [`CALIBRATION_STANCE_S`] seconds of exact upright stance (q = 0), when the IMUs are zeroed as
//! in Sec. III. Building a plan allocates; evaluating it does not.

use crate::rng::Rng;

/// Length of the upright stance at the start of every plan, s.
pub const CALIBRATION_STANCE_S: f64 = 1.0;

/// Which motion; in a configuration file by its [`id`](Self::id).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize)]
pub enum MotionKind {
    /// M1: stand to squat (Sec. III-A).
    #[serde(rename = "m1")]
    M1StandToSquat,
    /// M2: lift 15 kg from the ground to a desk at the side.
    #[serde(rename = "m2")]
    M2LiftSide,
    /// M3: lift 15 kg from the ground to a desk in front.
    #[serde(rename = "m3")]
    M3LiftFront,
    /// M4: step onto stairs of different heights.
    #[serde(rename = "m4")]
    M4Stairs,
    /// Static squat, held until [`MotionPlan::release`] (Sec. III-C).
    #[serde(rename = "static_squat")]
    StaticSquat,
    /// Periodic squat: hold 3 s, 3 s standing, eight cycles (Sec. III-C).
    #[serde(rename = "periodic_squat")]
    PeriodicSquat,
    /// Stair stepping onto a brick: hold 3 s, 2 s rest, eight cycles (Sec. III-C).
    #[serde(rename = "stair_stepping")]
    StairStepping,
    /// Standing still (for tests and calibration).
    #[serde(rename = "stand")]
    Stand,
}

impl MotionKind {
    /// The four training patterns of Sec. III-A.
    pub const TRAINING: [Self; 4] = [Self::M1StandToSquat, Self::M2LiftSide, Self::M3LiftFront, Self::M4Stairs];

    /// Short id (`m1` ... `m4`, `static_squat`, `periodic_squat`, `stair_stepping`, `stand`).
    pub fn id(self) -> &'static str {
        match self {
            Self::M1StandToSquat => "m1",
            Self::M2LiftSide => "m2",
            Self::M3LiftFront => "m3",
            Self::M4Stairs => "m4",
            Self::StaticSquat => "static_squat",
            Self::PeriodicSquat => "periodic_squat",
            Self::StairStepping => "stair_stepping",
            Self::Stand => "stand",
        }
    }

    /// Parses an id of [`MotionKind::id`] (also `static-squat` etc.).
    pub fn parse(name: &str) -> Option<Self> {
        let n = name.to_ascii_lowercase().replace('-', "_");
        [
            Self::M1StandToSquat,
            Self::M2LiftSide,
            Self::M3LiftFront,
            Self::M4Stairs,
            Self::StaticSquat,
            Self::PeriodicSquat,
            Self::StairStepping,
            Self::Stand,
        ]
        .into_iter()
        .find(|k| k.id() == n)
    }

    /// What the motion is, in words.
    pub fn description(self) -> &'static str {
        match self {
            Self::M1StandToSquat => "M1: stand to squat, ten repetitions",
            Self::M2LiftSide => "M2: lift 15 kg from the ground to a desk at the lateral side, ten repetitions",
            Self::M3LiftFront => "M3: lift 15 kg from the ground to a desk in front, ten repetitions",
            Self::M4Stairs => "M4: step onto stairs of 10-25 cm, ten repetitions",
            Self::StaticSquat => "static squat held until told to stop",
            Self::PeriodicSquat => "periodic squat: 3 s held, 3 s standing, eight cycles",
            Self::StairStepping => "stair stepping onto a 20 cm brick: 3 s held, 2 s rest, eight cycles",
            Self::Stand => "standing upright",
        }
    }
}

/// The leg's posture and loading at one instant. Angles in rad, lengths in m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Posture {
    /// Knee flexion (0 upright, positive bending).
    pub knee_flexion: f64,
    /// Knee ab/adduction (coronal), small.
    pub knee_coronal: f64,
    /// Ankle dorsiflexion: the shank's forward lean on the foot.
    pub ankle_dorsiflexion: f64,
    /// Ankle inversion, small.
    pub ankle_inversion: f64,
    /// MTP extension (toes bent up relative to the rear foot).
    pub mtp_extension: f64,
    /// Where the centre of pressure lies ahead of the ankle, along the foot.
    pub cop_forward: f64,
    /// Where the centre of pressure lies left (+y) of the foot's midline.
    pub cop_lateral: f64,
    /// Share of the body weight (and load) this leg carries; 0 with the foot in the air.
    pub support: f64,
    /// Mass carried in the hands, kg.
    pub load_kg: f64,
}

impl Posture {
    /// Upright double stance, q = 0, the centre of pressure 2 cm ahead of the ankle.
    pub const UPRIGHT: Self = Self {
        knee_flexion: 0.0,
        knee_coronal: 0.0,
        ankle_dorsiflexion: 0.0,
        ankle_inversion: 0.0,
        mtp_extension: 0.0,
        cop_forward: 0.02,
        cop_lateral: 0.0,
        support: 0.5,
        load_kg: 0.0,
    };

    fn lerp(&self, other: &Self, s: f64) -> Self {
        let l = |a: f64, b: f64| a + (b - a) * s;
        Self {
            knee_flexion: l(self.knee_flexion, other.knee_flexion),
            knee_coronal: l(self.knee_coronal, other.knee_coronal),
            ankle_dorsiflexion: l(self.ankle_dorsiflexion, other.ankle_dorsiflexion),
            ankle_inversion: l(self.ankle_inversion, other.ankle_inversion),
            mtp_extension: l(self.mtp_extension, other.mtp_extension),
            cop_forward: l(self.cop_forward, other.cop_forward),
            cop_lateral: l(self.cop_lateral, other.cop_lateral),
            support: l(self.support, other.support),
            load_kg: l(self.load_kg, other.load_kg),
        }
    }
}

/// A posture and the knee's flexion rate at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PostureSample {
    /// The posture.
    pub posture: Posture,
    /// d(knee flexion)/dt, rad/s.
    pub knee_flexion_rate: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    t: f64,
    posture: Posture,
}

/// A posture trajectory: key postures at increasing times, min-jerk in between, the last one
/// held.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionPlan {
    kind: MotionKind,
    keys: Vec<Key>,
    cursor: usize,
    /// Posture of a held plan's release (static squat), appended by `release`.
    released: bool,
}

fn min_jerk(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let s2 = s * s;
    (s2 * s * (10.0 - 15.0 * s + 6.0 * s2), 30.0 * s2 * (1.0 - s) * (1.0 - s))
}

/// Builds key lists: each `go` moves to a posture in a duration, `hold` stays.
struct Builder {
    keys: Vec<Key>,
    t: f64,
}

impl Builder {
    fn new() -> Self {
        let mut b = Self { keys: vec![Key { t: 0.0, posture: Posture::UPRIGHT }], t: 0.0 };
        b.hold(CALIBRATION_STANCE_S);
        b
    }

    fn last(&self) -> Posture {
        self.keys.last().map_or(Posture::UPRIGHT, |k| k.posture)
    }

    fn go(&mut self, duration: f64, posture: Posture) {
        self.t += duration.max(1e-3);
        self.keys.push(Key { t: self.t, posture });
    }

    fn hold(&mut self, duration: f64) {
        let p = self.last();
        self.go(duration, p);
    }
}

/// A squat posture at knee flexion `deg`: the shank leans forward by about a third of the knee
/// angle, the centre of pressure stays over the mid-foot.
fn squat(deg: f64, r: &mut Rng) -> Posture {
    let flex = deg.to_radians();
    Posture {
        knee_flexion: flex,
        knee_coronal: r.uniform_in(-0.02, 0.02),
        ankle_dorsiflexion: flex * r.uniform_in(0.30, 0.36),
        ankle_inversion: r.uniform_in(-0.02, 0.02),
        cop_forward: r.uniform_in(0.045, 0.07),
        ..Posture::UPRIGHT
    }
}

/// Typical shank length (knee to ankle) for placing the centre of pressure relative to the
/// knee, m.
const SHANK: f64 = 0.44;

/// Where the centre of pressure lies ahead of the ankle when it lies `offset` ahead of the
/// point below the knee (standing balance keeps it within a centimetre or two of that point).
fn cop_near_knee(ankle_dorsiflexion: f64, offset: f64) -> f64 {
    SHANK * ankle_dorsiflexion.sin() + offset
}

/// A relaxed standing posture (slightly flexed, some sway): the centre of pressure lies near
/// the point below the knee, so the knee carries a small moment either way.
fn stand(r: &mut Rng) -> Posture {
    let knee_flexion = r.uniform_in(0.02, 0.10);
    let ankle_dorsiflexion = 0.5 * knee_flexion + r.uniform_in(0.0, 0.03);
    Posture {
        knee_flexion,
        knee_coronal: r.uniform_in(-0.01, 0.01),
        ankle_dorsiflexion,
        ankle_inversion: r.uniform_in(-0.01, 0.01),
        cop_forward: cop_near_knee(ankle_dorsiflexion, r.uniform_in(-0.015, 0.01)),
        ..Posture::UPRIGHT
    }
}

fn jitter(r: &mut Rng, value: f64, fraction: f64) -> f64 {
    value * r.uniform_in(1.0 - fraction, 1.0 + fraction)
}

const LOAD_KG: f64 = 15.0;

impl MotionPlan {
    /// The plan of `kind`, its variation drawn from `seed`.
    pub fn new(kind: MotionKind, seed: u64) -> Self {
        let mut r = Rng::stream(seed, 0x4d07_1011);
        let mut b = Builder::new();
        match kind {
            MotionKind::Stand => {
                let s = stand(&mut r);
                b.go(1.0, s);
                b.hold(10.0);
            }
            MotionKind::M1StandToSquat => {
                for _ in 0..10 {
                    b.go(jitter(&mut r, 0.6, 0.2), stand(&mut r));
                    b.hold(jitter(&mut r, 0.6, 0.3));
                    let depth = r.uniform_in(80.0, 100.0);
                    b.go(jitter(&mut r, 1.5, 0.15), squat(depth, &mut r));
                    b.hold(jitter(&mut r, 0.8, 0.3));
                    b.go(jitter(&mut r, 1.5, 0.15), stand(&mut r));
                }
                b.hold(0.5);
            }
            MotionKind::M2LiftSide | MotionKind::M3LiftFront => {
                let side = kind == MotionKind::M2LiftSide;
                for _ in 0..10 {
                    b.go(jitter(&mut r, 0.5, 0.2), stand(&mut r));
                    b.hold(jitter(&mut r, 0.4, 0.3));
                    let mut low = squat(r.uniform_in(95.0, 110.0), &mut r);
                    if side {
                        // Reaching to the side shifts the weight onto the leg nearer the load.
                        low.support = r.uniform_in(0.55, 0.65);
                        low.cop_lateral = r.uniform_in(0.01, 0.025);
                    } else {
                        low.cop_forward += r.uniform_in(0.01, 0.025);
                    }
                    b.go(jitter(&mut r, 1.4, 0.15), low);
                    // Grasp: the load comes onto the body.
                    b.go(jitter(&mut r, 0.5, 0.2), Posture { load_kg: LOAD_KG, ..low });
                    let mut up = stand(&mut r);
                    up.load_kg = LOAD_KG;
                    if side {
                        up.support = r.uniform_in(0.55, 0.7);
                        up.cop_lateral = r.uniform_in(0.015, 0.03);
                    } else {
                        // Holding the load in front brings the centre of pressure forward.
                        up.cop_forward = cop_near_knee(up.ankle_dorsiflexion, r.uniform_in(0.0, 0.02));
                    }
                    b.go(jitter(&mut r, 1.4, 0.15), up);
                    // Place it on the desk: a slight knee bend while the arms reach.
                    let reach = Posture { knee_flexion: r.uniform_in(0.12, 0.25), ..up };
                    b.go(jitter(&mut r, 0.6, 0.2), reach);
                    b.go(jitter(&mut r, 0.4, 0.2), Posture { load_kg: 0.0, ..reach });
                }
                b.go(0.5, stand(&mut r));
                b.hold(0.5);
            }
            MotionKind::M4Stairs => {
                let heights = [0.10, 0.15, 0.20, 0.25];
                for rep in 0..10 {
                    let h = heights[rep % heights.len()] * r.uniform_in(0.95, 1.05);
                    stair_step(&mut b, &mut r, h, 0.0);
                }
                b.hold(0.5);
            }
            MotionKind::StaticSquat => {
                b.go(1.0, stand(&mut r));
                b.hold(1.0);
                b.go(2.0, squat(90.0, &mut r));
                b.hold(0.001);
            }
            MotionKind::PeriodicSquat => {
                b.go(1.0, stand(&mut r));
                b.hold(1.0);
                for _ in 0..8 {
                    b.go(1.5, squat(jitter(&mut r, 90.0, 0.05), &mut r));
                    b.hold(3.0);
                    b.go(1.5, stand(&mut r));
                    b.hold(3.0);
                }
            }
            MotionKind::StairStepping => {
                b.go(1.0, stand(&mut r));
                b.hold(1.0);
                for _ in 0..8 {
                    stair_step(&mut b, &mut r, 0.20, 3.0);
                    b.hold(2.0);
                }
            }
        }
        Self { kind, keys: b.keys, cursor: 0, released: false }
    }

    /// The motion.
    pub fn kind(&self) -> MotionKind {
        self.kind
    }

    /// When the last key posture is reached, s (a held plan stays there after).
    pub fn duration(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.t)
    }

    /// Whether the plan holds its last posture until [`MotionPlan::release`] (static squat).
    pub fn is_held(&self) -> bool {
        self.kind == MotionKind::StaticSquat && !self.released
    }

    /// Ends a held posture at time `t`: stand up over 2 s and stay standing. Allocates (a few
    /// keys); a no-op when already released or not held.
    pub fn release(&mut self, t: f64) {
        if !self.is_held() {
            return;
        }
        self.released = true;
        let at = t.max(self.duration());
        let p = self.sample(at).posture;
        self.keys.push(Key { t: at, posture: p });
        let standing = Posture {
            knee_flexion: 0.05,
            ankle_dorsiflexion: 0.03,
            cop_forward: cop_near_knee(0.03, 0.0),
            ..Posture::UPRIGHT
        };
        self.keys.push(Key { t: at + 2.0, posture: standing });
        self.keys.push(Key { t: at + 3.0, posture: standing });
    }

    /// The posture at time `t` (s). Fast for increasing `t` (a cursor), correct for any `t`.
    pub fn sample(&mut self, t: f64) -> PostureSample {
        let n = self.keys.len();
        if n == 0 {
            return PostureSample { posture: Posture::UPRIGHT, knee_flexion_rate: 0.0 };
        }
        if self.cursor >= n || self.keys[self.cursor].t > t {
            self.cursor = 0;
        }
        while self.cursor + 1 < n && self.keys[self.cursor + 1].t <= t {
            self.cursor += 1;
        }
        let a = &self.keys[self.cursor];
        if self.cursor + 1 >= n || t <= a.t {
            return PostureSample { posture: a.posture, knee_flexion_rate: 0.0 };
        }
        let b = &self.keys[self.cursor + 1];
        let span = b.t - a.t;
        let (s, ds) = min_jerk((t - a.t) / span);
        PostureSample {
            posture: a.posture.lerp(&b.posture, s),
            knee_flexion_rate: (b.posture.knee_flexion - a.posture.knee_flexion) * ds / span,
        }
    }
}

/// One step onto a stair of height `h` and back: lift the foot, place it (knee flexed by the
/// stair's height), shift the weight and extend (concentric), bring the other foot up; then
/// down: the other foot goes first while this knee bends under the full weight (eccentric),
/// and this foot returns to the ground. `hold` > 0 holds the loaded pose on the stair (stair
/// stepping of Sec. III-C) instead of stepping fully up.
fn stair_step(b: &mut Builder, r: &mut Rng, h: f64, hold: f64) {
    let flex_deg = 25.0 + 200.0 * h;
    let flex = jitter(r, flex_deg, 0.05).to_radians();
    let start = stand(r);
    b.go(jitter(r, 0.5, 0.2), start);
    b.hold(jitter(r, 0.4, 0.3));
    // Swing: the foot leaves the ground.
    let swing = Posture {
        knee_flexion: flex + 0.2,
        ankle_dorsiflexion: 0.1,
        support: 0.0,
        cop_forward: 0.05,
        ..start
    };
    b.go(jitter(r, 0.6, 0.15), swing);
    let placed = Posture {
        knee_flexion: flex,
        ankle_dorsiflexion: flex * r.uniform_in(0.25, 0.35),
        support: 0.1,
        cop_forward: r.uniform_in(0.04, 0.07),
        knee_coronal: r.uniform_in(-0.02, 0.02),
        ..start
    };
    b.go(jitter(r, 0.4, 0.2), placed);
    if hold > 0.0 {
        let loaded = Posture { support: r.uniform_in(0.6, 0.7), ..placed };
        b.go(jitter(r, 0.8, 0.15), loaded);
        b.hold(hold);
        b.go(jitter(r, 0.6, 0.15), placed);
    } else {
        // Weight onto the leg while the knee extends: stepping up.
        let up = Posture {
            knee_flexion: 0.08,
            ankle_dorsiflexion: 0.05,
            cop_forward: cop_near_knee(0.05, r.uniform_in(-0.015, 0.005)),
            support: 1.0,
            ..placed
        };
        b.go(jitter(r, 1.2, 0.15), up);
        // The other foot arrives: double stance on the stair.
        b.go(jitter(r, 0.3, 0.2), Posture { support: 0.5, ..up });
        b.hold(jitter(r, 0.4, 0.3));
        // Down: the whole weight on this leg while it bends and the other foot reaches down.
        let down = Posture {
            knee_flexion: flex * 0.8,
            ankle_dorsiflexion: flex * 0.3,
            cop_forward: r.uniform_in(0.04, 0.07),
            support: 1.0,
            ..up
        };
        b.go(jitter(r, 1.1, 0.15), down);
        b.go(jitter(r, 0.3, 0.2), Posture { support: 0.1, ..down });
    }
    b.go(jitter(r, 0.3, 0.2), Posture { support: 0.0, ..swing });
    b.go(jitter(r, 0.5, 0.2), stand(r));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_start_upright_and_blend_smoothly() {
        for kind in MotionKind::TRAINING {
            let mut plan = MotionPlan::new(kind, 3);
            let s = plan.sample(0.5);
            assert_eq!(s.posture, Posture::UPRIGHT, "{kind:?}");
            // Finite differences of the flexion match the analytic rate.
            let mut t = 1.0;
            while t < plan.duration() {
                let a = plan.sample(t - 1e-6).posture.knee_flexion;
                let b = plan.sample(t + 1e-6).posture.knee_flexion;
                let rate = plan.sample(t).knee_flexion_rate;
                assert!(((b - a) / 2e-6 - rate).abs() < 1e-4, "{kind:?} t {t}");
                t += 0.0173;
            }
        }
    }

    #[test]
    fn static_squat_holds_until_released() {
        let mut plan = MotionPlan::new(MotionKind::StaticSquat, 1);
        assert!(plan.is_held());
        let held = plan.sample(500.0).posture;
        assert!((held.knee_flexion.to_degrees() - 90.0).abs() < 1e-9);
        plan.release(600.0);
        assert!(!plan.is_held());
        assert!(plan.sample(603.0).posture.knee_flexion < 0.1);
        assert!((plan.sample(599.0).posture.knee_flexion - held.knee_flexion).abs() < 1e-12);
    }

    #[test]
    fn ids_round_trip() {
        for k in [MotionKind::M1StandToSquat, MotionKind::StaticSquat, MotionKind::StairStepping] {
            assert_eq!(MotionKind::parse(k.id()), Some(k));
        }
        assert_eq!(MotionKind::parse("periodic-squat"), Some(MotionKind::PeriodicSquat));
        assert_eq!(MotionKind::parse("m9"), None);
    }
}
