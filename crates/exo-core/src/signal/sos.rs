//! Second-order sections: the coefficient type, causal filtering (`sosfilt`), the steady-state
//! initial condition (`sosfilt_zi`) and zero-phase forward-backward filtering (`sosfiltfilt`).
//!
//! Conventions are SciPy's: a row is `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`; each section runs
//! in direct form II transposed, in the same operation order as `scipy.signal.sosfilt`.

use super::error::{SignalError, check_finite};

/// A cascade of second-order sections, validated: at least one section, all coefficients finite,
/// `a0 == 1` in every section (as SciPy requires).
#[derive(Debug, Clone, PartialEq)]
pub struct Sos {
    sections: Vec<[f64; 6]>,
}

impl Sos {
    /// Validates and wraps `sections` (rows `[b0, b1, b2, 1, a1, a2]`).
    pub fn new(sections: Vec<[f64; 6]>) -> Result<Self, SignalError> {
        if sections.is_empty() {
            return Err(SignalError::InvalidCount {
                name: "n_sections",
                value: 0,
                requirement: "sos must have at least one section".to_owned(),
            });
        }
        for (section, row) in sections.iter().enumerate() {
            if let Some(j) = row.iter().position(|c| !c.is_finite()) {
                return Err(SignalError::InvalidSos {
                    section,
                    message: format!("coefficient {j} = {} is not finite", row[j]),
                });
            }
            if row[3] != 1.0 {
                return Err(SignalError::InvalidSos {
                    section,
                    message: format!("a0 = sos[{section}][3] must be 1, got {}", row[3]),
                });
            }
        }
        Ok(Self { sections })
    }

    /// Builds from a row-major `(n_sections, 6)` buffer, as a numpy array is laid out.
    pub fn from_flat(flat: &[f64]) -> Result<Self, SignalError> {
        if !flat.len().is_multiple_of(6) {
            return Err(SignalError::InvalidCount {
                name: "sos.len()",
                value: flat.len(),
                requirement: "must be a multiple of 6 (rows [b0, b1, b2, a0, a1, a2])".to_owned(),
            });
        }
        let sections = flat
            .chunks_exact(6)
            .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
            .collect();
        Self::new(sections)
    }

    /// The sections, rows `[b0, b1, b2, a0, a1, a2]`.
    pub fn sections(&self) -> &[[f64; 6]] {
        &self.sections
    }

    /// Number of sections.
    pub fn n_sections(&self) -> usize {
        self.sections.len()
    }

    /// Edge-extension length of `sosfiltfilt`, computed exactly as SciPy does:
    /// `3 * (2 * n_sections + 1 - min(#{b2 == 0}, #{a2 == 0}))`.
    pub fn padlen(&self) -> usize {
        let zero_b2 = self.sections.iter().filter(|s| s[2] == 0.0).count();
        let zero_a2 = self.sections.iter().filter(|s| s[5] == 0.0).count();
        let ntaps = 2 * self.sections.len() + 1 - zero_b2.min(zero_a2);
        3 * ntaps
    }

    /// Magnitude of the frequency response at `f` (same unit as `fs`; pass `fs = 2` for
    /// frequencies normalized to Nyquist = 1): `|H(e^{j 2 pi f / fs})|`.
    pub fn gain_at(&self, f: f64, fs: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f / fs;
        // Evaluate each polynomial in z^-1 = e^{-jw}.
        let (c1, s1) = (w.cos(), -w.sin());
        let (c2, s2) = ((2.0 * w).cos(), -(2.0 * w).sin());
        self.sections
            .iter()
            .map(|s| {
                let num = (s[0] + s[1] * c1 + s[2] * c2, s[1] * s1 + s[2] * s2);
                let den = (s[3] + s[4] * c1 + s[5] * c2, s[4] * s1 + s[5] * s2);
                num.0.hypot(num.1) / den.0.hypot(den.1)
            })
            .product()
    }

    /// Steady-state state of every section for a unit step input, as `scipy.signal.sosfilt_zi`:
    /// filtering a constant `c` from state `c * zi` outputs the constant times the DC gain.
    pub fn steady_state(&self) -> Result<Vec<[f64; 2]>, SignalError> {
        let mut zi = Vec::with_capacity(self.sections.len());
        let mut scale = 1.0;
        for (section, s) in self.sections.iter().enumerate() {
            let z = section_zi(section, s)?;
            zi.push([scale * z[0], scale * z[1]]);
            scale *= (s[0] + s[1] + s[2]) / (s[3] + s[4] + s[5]);
        }
        Ok(zi)
    }
}

/// `lfilter_zi` of one section: solves `zi = A zi + B` for the transposed direct form II state
/// (A = companion(a)^T, B = b[1:] - a[1:] b0). Closed form of the 2x2 system.
fn section_zi(section: usize, s: &[f64; 6]) -> Result<[f64; 2], SignalError> {
    let (b0, b1, b2, a1, a2) = (s[0], s[1], s[2], s[4], s[5]);
    let denom = 1.0 + a1 + a2;
    if denom == 0.0 {
        return Err(SignalError::InvalidSos {
            section,
            message: "a pole at z = 1 (1 + a1 + a2 = 0): no steady state exists".to_owned(),
        });
    }
    let rhs0 = b1 - a1 * b0;
    let rhs1 = b2 - a2 * b0;
    let zi0 = (rhs0 + rhs1) / denom;
    Ok([zi0, rhs1 - a2 * zi0])
}

/// One sample through the cascade; the caller has checked that `x` is finite.
#[inline]
fn cascade_step(sections: &[[f64; 6]], state: &mut [[f64; 2]], x: f64) -> f64 {
    let mut cur = x;
    for (s, z) in sections.iter().zip(state.iter_mut()) {
        let y = s[0] * cur + z[0];
        z[0] = s[1] * cur - s[4] * y + z[1];
        z[1] = s[2] * cur - s[5] * y;
        cur = y;
    }
    cur
}

/// A causal SOS filter with its state, for online use. All memory is allocated by `new`;
/// `step` and `process_in_place` allocate nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct SosFilter {
    sections: Vec<[f64; 6]>,
    state: Vec<[f64; 2]>,
    zi: Vec<[f64; 2]>,
}

impl SosFilter {
    /// A filter at rest (zero state), as `sosfilt` without `zi`.
    pub fn new(sos: &Sos) -> Self {
        let n = sos.n_sections();
        // A pole at z = 1 has no steady state; `settle` reports it, a zero `zi` here is never used.
        let zi = sos.steady_state().unwrap_or_else(|_| vec![[0.0; 2]; n]);
        Self {
            sections: sos.sections.clone(),
            state: vec![[0.0; 2]; n],
            zi,
        }
    }

    /// A filter starting from `state` (one `[z0, z1]` per section, as SciPy's `zi`).
    pub fn with_state(sos: &Sos, state: &[[f64; 2]]) -> Result<Self, SignalError> {
        let mut f = Self::new(sos);
        f.set_state(state)?;
        Ok(f)
    }

    /// Replaces the state; `state` must have one finite `[z0, z1]` per section.
    pub fn set_state(&mut self, state: &[[f64; 2]]) -> Result<(), SignalError> {
        if state.len() != self.state.len() {
            return Err(SignalError::InvalidCount {
                name: "zi.len()",
                value: state.len(),
                requirement: format!("must equal n_sections = {}", self.state.len()),
            });
        }
        for (i, z) in state.iter().enumerate() {
            for (j, v) in z.iter().enumerate() {
                if !v.is_finite() {
                    return Err(SignalError::NonFiniteSample {
                        name: "zi",
                        index: 2 * i + j,
                        value: *v,
                    });
                }
            }
        }
        self.state.copy_from_slice(state);
        Ok(())
    }

    /// The current state, one `[z0, z1]` per section (SciPy's `zf`).
    pub fn state(&self) -> &[[f64; 2]] {
        &self.state
    }

    /// Number of sections.
    pub fn n_sections(&self) -> usize {
        self.sections.len()
    }

    /// Zeroes the state.
    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|z| *z = [0.0; 2]);
    }

    /// Sets the state to the steady state of a constant input `x0` (SciPy's `sosfilt_zi * x0`),
    /// so the output starts without a transient. Allocation-free.
    pub fn settle(&mut self, x0: f64) -> Result<(), SignalError> {
        if !x0.is_finite() {
            return Err(SignalError::NonFinite {
                name: "x0",
                value: x0,
            });
        }
        if let Some((section, s)) = self
            .sections
            .iter()
            .enumerate()
            .find(|(_, s)| 1.0 + s[4] + s[5] == 0.0)
        {
            return section_zi(section, s).map(|_| ());
        }
        for (z, zi) in self.state.iter_mut().zip(&self.zi) {
            *z = [zi[0] * x0, zi[1] * x0];
        }
        Ok(())
    }

    /// Filters one sample. A non-finite `x` is rejected and leaves the state unchanged.
    #[inline]
    pub fn step(&mut self, x: f64) -> Result<f64, SignalError> {
        if !x.is_finite() {
            return Err(SignalError::NonFinite {
                name: "x",
                value: x,
            });
        }
        Ok(cascade_step(&self.sections, &mut self.state, x))
    }

    /// Filters a block in place. If any sample is not finite, nothing is changed.
    pub fn process_in_place(&mut self, x: &mut [f64]) -> Result<(), SignalError> {
        check_finite("x", x)?;
        for v in x.iter_mut() {
            *v = cascade_step(&self.sections, &mut self.state, *v);
        }
        Ok(())
    }
}

/// `scipy.signal.sosfilt(sos, x)`: causal filtering from zero state.
pub fn sosfilt(sos: &Sos, x: &[f64]) -> Result<Vec<f64>, SignalError> {
    let mut y = x.to_vec();
    SosFilter::new(sos).process_in_place(&mut y)?;
    Ok(y)
}

/// `scipy.signal.sosfilt_zi(sos)`: the steady-state initial condition for a unit step.
pub fn sosfilt_zi(sos: &Sos) -> Result<Vec<[f64; 2]>, SignalError> {
    sos.steady_state()
}

/// `scipy.signal.sosfiltfilt(sos, x)` with SciPy's defaults: odd extension of
/// `padlen = sos.padlen()` samples at each end, a forward pass from `zi * ext[0]`, a backward
/// pass from `zi * y[last]`, then the extension removed. Needs `x.len() > padlen`.
pub fn sosfiltfilt(sos: &Sos, x: &[f64]) -> Result<Vec<f64>, SignalError> {
    check_finite("x", x)?;
    let edge = sos.padlen();
    let n = x.len();
    if n <= edge {
        return Err(SignalError::TooShort {
            name: "x",
            len: n,
            requirement: format!(
                "sosfiltfilt needs more than padlen = {edge} samples for this {}-section filter",
                sos.n_sections()
            ),
        });
    }
    let zi = sos.steady_state()?;
    // Odd extension: 2 x[0] - x[edge..1], x, 2 x[n-1] - x[n-2..n-1-edge].
    let mut ext = Vec::with_capacity(n + 2 * edge);
    ext.extend((1..=edge).rev().map(|i| 2.0 * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=edge).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));

    let sections = sos.sections();
    let mut state: Vec<[f64; 2]> = zi.iter().map(|z| [z[0] * ext[0], z[1] * ext[0]]).collect();
    for v in ext.iter_mut() {
        *v = cascade_step(sections, &mut state, *v);
    }
    let y_last = ext[ext.len() - 1];
    for (s, z) in state.iter_mut().zip(&zi) {
        *s = [z[0] * y_last, z[1] * y_last];
    }
    for v in ext.iter_mut().rev() {
        *v = cascade_step(sections, &mut state, *v);
    }
    Ok(ext[edge..edge + n].to_vec())
}
