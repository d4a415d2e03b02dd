//! EMG co-contraction command strategies, after Borzelli et al.
//! (`emg-stiffness-command-strategies.md`, Sec. 2.3, "Tracking task" sessions, and Fig. 3).
//!
//! - Co-contraction `c = min(m_FCR, m_ECR)` of the two antagonists' envelopes, each with the rest
//!   level subtracted and normalised to the maximum voluntary co-contraction
//!   ([`CoContraction`], on [`crate::signal::MvcNormalization`] with amplitude subtraction, the
//!   study's).
//! - The command: the perturbation amplitude (or, on an assistive device, the assistance) scaled
//!   by `max(0, 1 - c / c_th)`, `c_th` = 0.25 ([`PAPER_THRESHOLD`]), full without co-contraction
//!   and nothing from `c_th` on; `c` is the sample ([`StiffnessLaw::Proportional`]) or the mean
//!   over the last 1 s or 2 s ([`StiffnessLaw::Integral`], a running window,
//!   [`RunningMean`]). [`StiffnessLaw::Baseline`] (no aid: scale 1) and
//!   [`StiffnessLaw::Control`] (no perturbation: scale 0) are the study's two references.
//!
//! Every law is allocation-free after construction, O(1) per sample and bounded for any input:
//! the scale is always in [0, 1]. A non-finite co-contraction is refused
//! ([`SampleStatus::Rejected`]): it does not enter the window and the scale holds its last
//! value (at start the reference scale: 1, no aid, what the device gives before it has a
//! reading; 0 for Control).
//! A co-contraction beyond +-[`MAX_CO_CONTRACTION`] (4096 times the maximum voluntary one: a
//! sensor fault, not a muscle) enters the window clamped ([`SampleStatus::Clamped`]).
//!
//! The window's sum is kept exactly: each sample is quantised to 2^-36 (about 1.5e-11) and
//! summed in integers, so the running mean has no drift however long it runs, and equals the
//! mean of the quantised samples to the last bit of the one division.
//!
//! [`EmgCommandChain`] is the whole online path of a device: two raw EMG channels at 1 kHz
//! through the study's envelope chain run causally ([`crate::signal::stiffness::OnlineStudyEnvelope`]),
//! their co-contraction and a law, a command every 10 ms.
//!
//! # On the knee device
//!
//! The same laws command exo's knee exoskeleton from two EMG channels of the knee's antagonists
//! (vastus lateralis and biceps femoris, their envelopes resampled to the 100 Hz control tick):
//! [`CoContraction::of`] each tick, [`CommandStrategy::step`] on it. In the study the device's
//! aid is what it takes away from the perturbation, `1 - scale`, which grows with the wearer's
//! co-contraction: the device rewards stiffening. On the knee the same law gives either sign,
//! inside the force limits the controller already enforces: `F_ref = F_min + (1 - scale)
//! (F_law - F_min)` is the study's (the device assists as the wearer stiffens the knee), and
//! `F_min + scale (F_law - F_min)` assists a relaxed wearer and withdraws as they co-contract
//! (assistance scaled by `max(0, 1 - c / c_th)`). Which one a knee device wants is a design
//! choice the study does not test.

use crate::signal::stiffness::OnlineStudyEnvelope;
use crate::signal::{MvcNormalization, SignalError};

/// The study's co-contraction threshold: from it on the aid is full (the perturbation nothing).
pub const PAPER_THRESHOLD: f64 = 0.25;

/// The rate the study's EMG is resampled to, and its laws run at, Hz.
pub const PAPER_RATE_HZ: f64 = 100.0;

/// The largest co-contraction magnitude a window takes (4096 times the maximum voluntary one:
/// a sensor fault, not a muscle); beyond it samples are clamped.
pub const MAX_CO_CONTRACTION: f64 = 4096.0;

/// Quantum of the window's fixed-point sum: 2^-36 (its inverse multiplies: exact, a power of two).
const QUANTUM: f64 = 1.0 / (1u64 << 36) as f64;
const PER_QUANTUM: f64 = (1u64 << 36) as f64;

/// The longest window, samples (100 s at 100 Hz).
pub const MAX_WINDOW: usize = 10_000;

/// Errors building a law; each names the setting and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CoContractionError {
    /// A setting out of its domain.
    #[error("co-contraction {name} must be {expected}, got {value}")]
    Invalid {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
    /// A channel's normalisation.
    #[error("co-contraction normalisation: {0}")]
    Signal(#[from] SignalError),
}

/// Co-contraction of two antagonists from their envelopes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoContraction {
    flexor: MvcNormalization,
    extensor: MvcNormalization,
}

impl CoContraction {
    /// Each channel's rest level and maximum-voluntary-co-contraction level (envelope units,
    /// `mvcc > rest`, finite); the normalised activations are not clamped, as the study's.
    pub fn new(
        flexor_rest: f64,
        flexor_mvcc: f64,
        extensor_rest: f64,
        extensor_mvcc: f64,
    ) -> Result<Self, CoContractionError> {
        Ok(Self {
            flexor: MvcNormalization::new(flexor_mvcc, flexor_rest, false)?,
            extensor: MvcNormalization::new(extensor_mvcc, extensor_rest, false)?,
        })
    }

    /// The normalised activations `(m_flexor, m_extensor)` of two envelope samples.
    #[inline]
    pub fn activations(&self, flexor: f64, extensor: f64) -> (f64, f64) {
        (self.flexor.apply(flexor), self.extensor.apply(extensor))
    }

    /// The co-contraction of two envelope samples; NaN if either is not finite.
    #[inline]
    pub fn of(&self, flexor: f64, extensor: f64) -> f64 {
        let (f, e) = self.activations(flexor, extensor);
        co_contraction(f, e)
    }
}

/// `min(m_flexor, m_extensor)`; NaN if either is NaN (`f64::min` would return the other).
#[inline]
pub fn co_contraction(m_flexor: f64, m_extensor: f64) -> f64 {
    if m_flexor.is_nan() || m_extensor.is_nan() {
        f64::NAN
    } else {
        m_flexor.min(m_extensor)
    }
}

/// The study's scale of the perturbation for a co-contraction `c`: `max(0, 1 - c / c_th)`,
/// at most 1 (a negative `c`, below rest, is no co-contraction). `c` must not be NaN.
#[inline]
pub fn perturbation_scale(c: f64, threshold: f64) -> f64 {
    (1.0 - c / threshold).clamp(0.0, 1.0)
}

/// The mean of the last `window` samples, O(1) per sample, exact in fixed point (see the module
/// documentation). Allocates its buffer once, in [`RunningMean::new`].
#[derive(Debug, Clone)]
pub struct RunningMean {
    samples: Box<[i64]>,
    next: usize,
    len: usize,
    sum: i64,
}

impl RunningMean {
    /// A window of `window` samples, 1..=[`MAX_WINDOW`].
    pub fn new(window: usize) -> Result<Self, CoContractionError> {
        if !(1..=MAX_WINDOW).contains(&window) {
            return Err(CoContractionError::Invalid {
                name: "window",
                value: window as f64,
                expected: "1 to 10000 samples",
            });
        }
        Ok(Self {
            samples: vec![0; window].into_boxed_slice(),
            next: 0,
            len: 0,
            sum: 0,
        })
    }

    /// The window's length, samples.
    pub fn window(&self) -> usize {
        self.samples.len()
    }

    /// Samples in the window (fewer than [`Self::window`] until it has filled).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no sample has been pushed since the start or the last reset.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a finite sample (clamped to +-[`MAX_CO_CONTRACTION`]), dropping the oldest once the
    /// window is full; the mean after it. A non-finite sample is the caller's to refuse: here
    /// it is taken as 0.
    #[inline]
    pub fn push(&mut self, x: f64) -> f64 {
        let x = if x.is_finite() {
            x.clamp(-MAX_CO_CONTRACTION, MAX_CO_CONTRACTION)
        } else {
            0.0
        };
        // |x| <= 2^12, so |q| <= 2^48 and the sum of at most 10^4 < 2^14 of them fits an i64.
        // Rounded half away from zero by hand: `f64::round` is a library call on generic x86-64.
        let y = x * PER_QUANTUM;
        let q = (y + 0.5_f64.copysign(y)) as i64;
        if self.len == self.samples.len() {
            self.sum -= self.samples[self.next];
        } else {
            self.len += 1;
        }
        self.samples[self.next] = q;
        self.sum += q;
        self.next += 1;
        if self.next == self.samples.len() {
            self.next = 0;
        }
        self.mean()
    }

    /// The mean of the samples in the window (0 when empty).
    #[inline]
    pub fn mean(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            self.sum as f64 * QUANTUM / self.len as f64
        }
    }

    /// Empties the window.
    pub fn reset(&mut self) {
        self.next = 0;
        self.len = 0;
        self.sum = 0;
    }
}

/// The study's sessions as command laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StiffnessLaw {
    /// No perturbation at all (the Control session): scale 0.
    Control,
    /// No aid (the Baseline session): scale 1.
    Baseline,
    /// The sample's co-contraction (the Proportional session).
    Proportional,
    /// The mean co-contraction of the last `window_s` seconds (the Integral 1 s and 2 s sessions).
    Integral {
        /// The window, s.
        window_s: f64,
    },
}

impl StiffnessLaw {
    /// The study's name of the session.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Control => "Control",
            Self::Baseline => "Baseline",
            Self::Proportional => "Proportional",
            Self::Integral { window_s } if (*window_s - 1.0).abs() < 1e-9 => "Integral 1s",
            Self::Integral { window_s } if (*window_s - 2.0).abs() < 1e-9 => "Integral 2s",
            Self::Integral { .. } => "Integral",
        }
    }

    /// The law called `name`: a session's name as [`StiffnessLaw::name`] gives it, in any case,
    /// with `-`, `_` or a space between its words (`Integral 1s`, `integral-1s`), or `integral`
    /// with its `window_s`. The window's range is checked where the law is used
    /// ([`CommandStrategy::new`]).
    pub fn parse(name: &str, window_s: Option<f64>) -> Result<Self, LawNameError> {
        let n = name.trim().to_ascii_lowercase().replace(['_', ' '], "-");
        match (n.as_str(), window_s) {
            ("control", None) => Ok(Self::Control),
            ("baseline", None) => Ok(Self::Baseline),
            ("proportional", None) => Ok(Self::Proportional),
            ("integral-1s", None) => Ok(Self::Integral { window_s: 1.0 }),
            ("integral-2s", None) => Ok(Self::Integral { window_s: 2.0 }),
            ("integral", Some(window_s)) => Ok(Self::Integral { window_s }),
            ("integral", None) => Err(LawNameError::NeedsWindow),
            ("control" | "baseline" | "proportional" | "integral-1s" | "integral-2s", Some(_)) => {
                Err(LawNameError::TakesNoWindow(name.to_owned()))
            }
            _ => Err(LawNameError::Unknown(name.to_owned())),
        }
    }
}

/// Why [`StiffnessLaw::parse`] did not understand a law's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LawNameError {
    /// No law has that name.
    #[error(
        "law must be control, baseline, proportional, integral-1s, integral-2s or integral, got '{0}'"
    )]
    Unknown(String),
    /// `integral` without a window.
    #[error("law 'integral' needs window_s")]
    NeedsWindow,
    /// A window given to a law that has its own, or none.
    #[error("law '{0}' takes no window_s")]
    TakesNoWindow(String),
}

/// What became of a co-contraction sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleStatus {
    /// Used as it is.
    Used,
    /// Used, clamped to +-[`MAX_CO_CONTRACTION`].
    Clamped,
    /// Not finite: refused; the scale holds its last value.
    Rejected,
}

/// One step's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessCommand {
    /// The perturbation's (or the assistance's) scale, in [0, 1].
    pub scale: f64,
    /// The co-contraction the scale came from (the sample or the window's mean; NaN for the
    /// reference laws and before any sample).
    pub co_contraction: f64,
    /// What became of the sample.
    pub status: SampleStatus,
}

/// A command law running on a stream of co-contraction samples.
#[derive(Debug, Clone)]
pub struct CommandStrategy {
    law: StiffnessLaw,
    threshold: f64,
    window: Option<RunningMean>,
    last: StiffnessCommand,
}

impl CommandStrategy {
    /// `law` at `rate_hz` (the samples' rate; the study's [`PAPER_RATE_HZ`]) with the threshold
    /// `threshold` (> 0, finite; the study's [`PAPER_THRESHOLD`]). An integral window is
    /// `round(window_s * rate_hz)` samples, at least one.
    pub fn new(
        law: StiffnessLaw,
        threshold: f64,
        rate_hz: f64,
    ) -> Result<Self, CoContractionError> {
        if !(threshold.is_finite() && threshold > 0.0) {
            return Err(CoContractionError::Invalid {
                name: "threshold",
                value: threshold,
                expected: "finite and > 0",
            });
        }
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1e5) {
            return Err(CoContractionError::Invalid {
                name: "rate_hz",
                value: rate_hz,
                expected: "in (0, 1e5] Hz",
            });
        }
        let window = match law {
            StiffnessLaw::Integral { window_s } => {
                if !(window_s.is_finite()
                    && window_s > 0.0
                    && window_s * rate_hz <= MAX_WINDOW as f64)
                {
                    return Err(CoContractionError::Invalid {
                        name: "window_s",
                        value: window_s,
                        expected: "> 0 s and at most 10000 samples at the rate",
                    });
                }
                Some(RunningMean::new(
                    ((window_s * rate_hz).round() as usize).max(1),
                )?)
            }
            _ => None,
        };
        let mut s = Self {
            law,
            threshold,
            window,
            last: StiffnessCommand {
                scale: 1.0,
                co_contraction: f64::NAN,
                status: SampleStatus::Used,
            },
        };
        s.reset();
        Ok(s)
    }

    /// The law.
    pub fn law(&self) -> StiffnessLaw {
        self.law
    }

    /// The window of an integral law, samples.
    pub fn window(&self) -> Option<usize> {
        self.window.as_ref().map(RunningMean::window)
    }

    /// Back to the start: an empty window, the reference scale.
    pub fn reset(&mut self) {
        if let Some(w) = &mut self.window {
            w.reset();
        }
        let scale = if self.law == StiffnessLaw::Control {
            0.0
        } else {
            1.0
        };
        self.last = StiffnessCommand {
            scale,
            co_contraction: f64::NAN,
            status: SampleStatus::Used,
        };
    }

    /// One sample of co-contraction in, the command out. Allocation-free, O(1), never panics.
    #[inline]
    pub fn step(&mut self, c: f64) -> StiffnessCommand {
        if !c.is_finite() {
            return StiffnessCommand {
                status: SampleStatus::Rejected,
                ..self.last
            };
        }
        let status = if c.abs() > MAX_CO_CONTRACTION {
            SampleStatus::Clamped
        } else {
            SampleStatus::Used
        };
        let c = c.clamp(-MAX_CO_CONTRACTION, MAX_CO_CONTRACTION);
        let (scale, used) = match self.law {
            StiffnessLaw::Control => (0.0, f64::NAN),
            StiffnessLaw::Baseline => (1.0, f64::NAN),
            StiffnessLaw::Proportional => (perturbation_scale(c, self.threshold), c),
            StiffnessLaw::Integral { .. } => match &mut self.window {
                Some(w) => {
                    let mean = w.push(c);
                    (perturbation_scale(mean, self.threshold), mean)
                }
                None => (1.0, f64::NAN),
            },
        };
        self.last = StiffnessCommand {
            scale,
            co_contraction: used,
            status,
        };
        self.last
    }
}

/// The largest raw EMG magnitude [`EmgCommandChain`] takes, in the channels' units (1e12: no
/// amplifier gives it in any unit; a sample beyond is a fault, and would overflow the filters).
pub const MAX_RAW_EMG: f64 = 1e12;

/// The online path from two raw EMG channels to a command: each channel through the study's
/// envelope chain run causally, their co-contraction, a law. Allocation-free after `new`.
#[derive(Debug, Clone)]
pub struct EmgCommandChain {
    flexor: OnlineStudyEnvelope,
    extensor: OnlineStudyEnvelope,
    pair: CoContraction,
    strategy: CommandStrategy,
    last: StiffnessCommand,
}

impl EmgCommandChain {
    /// Raw EMG at `fs` (a multiple of 100 Hz), the channels' normalisation `pair` (rest and
    /// maximum co-contraction of each envelope, best measured through this same online chain),
    /// and the law, which runs at the envelope's 100 Hz.
    pub fn new(
        fs: f64,
        pair: CoContraction,
        law: StiffnessLaw,
        threshold: f64,
    ) -> Result<Self, CoContractionError> {
        let strategy = CommandStrategy::new(
            law,
            threshold,
            crate::signal::stiffness::STUDY_ENVELOPE_RATE_HZ,
        )?;
        let last = strategy.last;
        Ok(Self {
            flexor: OnlineStudyEnvelope::new(fs)?,
            extensor: OnlineStudyEnvelope::new(fs)?,
            pair,
            strategy,
            last,
        })
    }

    /// One raw sample of each channel. `Some(command)` every `fs / 100`-th sample; a sample
    /// pair with a value that is not finite or beyond +-[`MAX_RAW_EMG`] is refused for both
    /// channels (they stay in step, and no filter state can overflow) and answered at once
    /// with the last command, [`SampleStatus::Rejected`].
    #[inline]
    pub fn step(&mut self, flexor: f64, extensor: f64) -> Option<StiffnessCommand> {
        // NaN fails the comparison too.
        if !(flexor.abs() <= MAX_RAW_EMG && extensor.abs() <= MAX_RAW_EMG) {
            return Some(StiffnessCommand {
                status: SampleStatus::Rejected,
                ..self.last
            });
        }
        // Both are bounded, so neither filter refuses: their phases stay equal.
        let f = self.flexor.step(flexor).ok().flatten();
        let e = self.extensor.step(extensor).ok().flatten();
        match (f, e) {
            (Some(f), Some(e)) => {
                self.last = self.strategy.step(self.pair.of(f, e));
                Some(self.last)
            }
            _ => None,
        }
    }

    /// The law's last command.
    pub fn last(&self) -> StiffnessCommand {
        self.last
    }

    /// Back to rest: filters, window and the reference scale.
    pub fn reset(&mut self) {
        self.flexor.reset();
        self.extensor.reset();
        self.strategy.reset();
        self.last = self.strategy.last;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_session_name_parses_back_to_its_law_and_bad_names_say_why() {
        let sessions = [
            StiffnessLaw::Control,
            StiffnessLaw::Baseline,
            StiffnessLaw::Proportional,
            StiffnessLaw::Integral { window_s: 1.0 },
            StiffnessLaw::Integral { window_s: 2.0 },
        ];
        for law in sessions {
            assert_eq!(
                StiffnessLaw::parse(law.name(), None),
                Ok(law),
                "{}",
                law.name()
            );
        }
        assert_eq!(
            StiffnessLaw::parse("INTEGRAL_2S", None),
            Ok(StiffnessLaw::Integral { window_s: 2.0 })
        );
        assert_eq!(
            StiffnessLaw::parse("integral", Some(1.5)),
            Ok(StiffnessLaw::Integral { window_s: 1.5 })
        );
        assert_eq!(
            StiffnessLaw::parse("integral", None),
            Err(LawNameError::NeedsWindow)
        );
        assert_eq!(
            StiffnessLaw::parse("Baseline", Some(1.0)),
            Err(LawNameError::TakesNoWindow("Baseline".into()))
        );
        let unknown = StiffnessLaw::parse("integral-3s", None).unwrap_err();
        assert_eq!(unknown, LawNameError::Unknown("integral-3s".into()));
        assert!(unknown.to_string().contains("integral-1s"), "{unknown}");
    }

    #[test]
    fn the_scale_is_full_without_co_contraction_and_nothing_from_the_threshold() {
        let mut p =
            CommandStrategy::new(StiffnessLaw::Proportional, PAPER_THRESHOLD, PAPER_RATE_HZ)
                .unwrap();
        assert_eq!(p.step(0.0).scale, 1.0);
        assert_eq!(p.step(0.125).scale, 0.5);
        assert_eq!(p.step(0.25).scale, 0.0);
        assert_eq!(p.step(0.9).scale, 0.0);
        assert_eq!(p.step(-0.1).scale, 1.0, "below rest is no co-contraction");
        let nan = p.step(f64::NAN);
        assert_eq!(
            (nan.status, nan.scale),
            (SampleStatus::Rejected, 1.0),
            "holds the last scale"
        );
        let huge = p.step(1e300);
        assert_eq!((huge.status, huge.scale), (SampleStatus::Clamped, 0.0));
    }

    #[test]
    fn the_integral_law_scales_by_the_mean_of_its_window_and_skips_refused_samples() {
        let mut i =
            CommandStrategy::new(StiffnessLaw::Integral { window_s: 1.0 }, 0.25, 100.0).unwrap();
        assert_eq!(i.window(), Some(100));
        for _ in 0..100 {
            i.step(0.1);
        }
        assert!((i.step(0.1).co_contraction - 0.1).abs() < 1e-11);
        i.step(f64::NAN);
        for _ in 0..50 {
            i.step(0.3);
        }
        let c = i.step(0.3);
        // 51 of 0.3 and 49 of 0.1 in the window (the NaN did not enter it).
        assert!(
            (c.co_contraction - (51.0 * 0.3 + 49.0 * 0.1) / 100.0).abs() < 1e-11,
            "{c:?}"
        );
        assert!((c.scale - (1.0 - c.co_contraction / 0.25)).abs() < 1e-12);
        i.reset();
        assert_eq!(i.step(0.0).scale, 1.0);
    }

    #[test]
    fn the_reference_laws_and_bad_settings() {
        let mut control = CommandStrategy::new(StiffnessLaw::Control, 0.25, 100.0).unwrap();
        let mut baseline = CommandStrategy::new(StiffnessLaw::Baseline, 0.25, 100.0).unwrap();
        assert_eq!(
            (control.step(0.5).scale, baseline.step(0.5).scale),
            (0.0, 1.0)
        );
        assert_eq!(
            StiffnessLaw::Integral { window_s: 2.0 }.name(),
            "Integral 2s"
        );
        for (law, threshold, rate) in [
            (StiffnessLaw::Proportional, 0.0, 100.0),
            (StiffnessLaw::Proportional, 0.25, f64::NAN),
            (StiffnessLaw::Integral { window_s: -1.0 }, 0.25, 100.0),
            (StiffnessLaw::Integral { window_s: 1e9 }, 0.25, 100.0),
        ] {
            assert!(
                CommandStrategy::new(law, threshold, rate).is_err(),
                "{law:?} {threshold} {rate}"
            );
        }
        assert!(
            CoContraction::new(1.0, 0.5, 0.0, 1.0).is_err(),
            "mvcc below rest"
        );
        let c = CoContraction::new(2.0, 12.0, 1.0, 21.0).unwrap();
        assert!((c.of(7.0, 11.0) - 0.5).abs() < 1e-15);
        assert!(c.of(f64::NAN, 11.0).is_nan());
    }

    #[test]
    fn the_chain_commands_every_tenth_sample_from_both_channels_and_refuses_a_bad_pair() {
        let pair = CoContraction::new(0.0, 1.0, 0.0, 1.0).unwrap();
        let mut chain =
            EmgCommandChain::new(1000.0, pair, StiffnessLaw::Proportional, 0.25).unwrap();
        let mut flexor = crate::signal::stiffness::OnlineStudyEnvelope::new(1000.0).unwrap();
        let mut extensor = crate::signal::stiffness::OnlineStudyEnvelope::new(1000.0).unwrap();
        let mut law = CommandStrategy::new(StiffnessLaw::Proportional, 0.25, 100.0).unwrap();
        let mut commands = 0;
        for k in 0..2000 {
            let (f, e) = ((k as f64 * 0.9).sin() * 0.3, (k as f64 * 1.3).cos() * 0.2);
            if k == 777 {
                let refused = chain.step(f64::NAN, e).unwrap();
                assert_eq!(refused.status, SampleStatus::Rejected);
                assert_eq!(refused.scale, chain.last().scale);
            }
            let got = chain.step(f, e);
            let want = match (flexor.step(f).unwrap(), extensor.step(e).unwrap()) {
                (Some(a), Some(b)) => Some(law.step(pair.of(a, b))),
                _ => None,
            };
            assert_eq!(got, want, "{k}");
            commands += usize::from(got.is_some());
        }
        assert_eq!(commands, 200);
        chain.reset();
        assert_eq!(chain.last().scale, 1.0);
    }
}
