//! Centroid defuzzification of the aggregated output set
//! `mu(y) = max_k min(w_k, mu_k(y))` (`w_k`: activation of output set k).
//!
//! - [`GridCentroid`]: scikit-fuzzy's `defuzz(x, mu, 'centroid')` on a sampled universe. It
//!   samples `mu` at the grid points and takes the centroid of the piecewise-linear
//!   interpolant of the samples, trapezoid by trapezoid. scikit-fuzzy branches into
//!   rectangle, triangle and trapezoid cases; they are all the same exact formula for a linear
//!   piece (area `h (y1 + y2) / 2`, first moment `h (x1 (2 y1 + y2) + x2 (y1 + 2 y2)) / 6`), and
//!   here that one formula is used without division: equal to scikit-fuzzy up to rounding.
//! - [`ExactCentroid`]: the centroid of `mu` itself, with no discretisation error. `mu` is
//!   piecewise linear; its kinks are the sets' vertices, the points where a set reaches its
//!   activation, and the crossings of different sets. The first two kinds are collected and
//!   sorted; between consecutive ones every clipped set is linear, so `mu` is the upper
//!   envelope of a few lines there, which is integrated exactly by walking the envelope.

use crate::error::FuzzyError;
use crate::membership::MembershipFn;
use crate::variable::Universe;

/// How the output universe is sampled for [`crate::Defuzzifier::Centroid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discretisation {
    /// `np.linspace(min, max, points)`, bit for bit: `x_i = i * ((max - min) / (points - 1)) + min`
    /// and `x_last = max`. At least 2 points.
    Linspace {
        /// Number of points, >= 2.
        points: usize,
    },
    /// `np.arange(min, max + step, step)` bit for bit (`x_i = min + i * ((min + step) - min)`,
    /// `ceil((max + step - min) / step)` points), the scikit-fuzzy idiom for a universe that
    /// includes `max`; a point that numpy's rounding puts beyond `max + step / 2` is dropped.
    Arange {
        /// Spacing, finite and > 0.
        step: f64,
    },
}

/// Most points a discretisation may have (8 MB of samples per output set at most).
pub const MAX_POINTS: usize = 1 << 20;

impl Discretisation {
    /// The sample points on `universe`, validated: at least 2, at most [`MAX_POINTS`], strictly
    /// increasing.
    pub fn points(&self, universe: Universe) -> Result<Vec<f64>, FuzzyError> {
        let (min, max) = (universe.min(), universe.max());
        let x: Vec<f64> = match *self {
            Self::Linspace { points } => {
                if points < 2 {
                    return Err(bad("points", points as f64, "at least 2 points are needed"));
                }
                if points > MAX_POINTS {
                    return Err(bad("points", points as f64, "more than MAX_POINTS"));
                }
                let step = (max - min) / (points - 1) as f64;
                let mut x: Vec<f64> = (0..points).map(|i| i as f64 * step + min).collect();
                if let Some(last) = x.last_mut() {
                    *last = max;
                }
                x
            }
            Self::Arange { step } => {
                if !(step.is_finite() && step > 0.0) {
                    return Err(bad("step", step, "must be finite and positive"));
                }
                let count = ((max + step - min) / step).ceil();
                if count.is_nan() || count > MAX_POINTS as f64 {
                    return Err(bad("step", step, "gives more than MAX_POINTS points"));
                }
                let delta = (min + step) - min;
                (0..count as usize).map(|i| min + i as f64 * delta).take_while(|&v| v <= max + 0.5 * step).collect()
            }
        };
        let value = match *self {
            Self::Linspace { points } => points as f64,
            Self::Arange { step } => step,
        };
        let field = if matches!(self, Self::Linspace { .. }) { "points" } else { "step" };
        if x.len() < 2 {
            return Err(bad(field, value, "gives fewer than 2 points"));
        }
        if x.windows(2).any(|w| w[0].partial_cmp(&w[1]) != Some(std::cmp::Ordering::Less)) {
            return Err(bad(field, value, "gives points that are not strictly increasing"));
        }
        Ok(x)
    }
}

fn bad(field: &'static str, value: f64, reason: &'static str) -> FuzzyError {
    FuzzyError::InvalidDiscretisation { field, value, reason }
}

/// Area and first moment of the linear piece from `(x1, y1)` to `(x2, y2)`.
#[inline]
fn piece(x1: f64, y1: f64, x2: f64, y2: f64) -> (f64, f64) {
    let h = x2 - x1;
    (0.5 * h * (y1 + y2), h * (x1 * (2.0 * y1 + y2) + x2 * (y1 + 2.0 * y2)) * (1.0 / 6.0))
}

/// The sampled centroid, with the output sets sampled once at construction.
#[derive(Debug, Clone)]
pub(crate) struct GridCentroid {
    x: Vec<f64>,
    /// `samples[k * n + i]`: degree of output set k at `x[i]`.
    samples: Vec<f64>,
    /// Per set, the index range where its samples are non-zero (empty if none are).
    support: Vec<(usize, usize)>,
    aggregate: Vec<f64>,
}

impl GridCentroid {
    pub(crate) fn new(x: Vec<f64>, sets: &[MembershipFn]) -> Self {
        let n = x.len();
        let mut samples = Vec::with_capacity(sets.len() * n);
        let mut support = Vec::with_capacity(sets.len());
        for mf in sets {
            let row_start = samples.len();
            samples.extend(x.iter().map(|&xi| mf.degree(xi)));
            let row = &samples[row_start..];
            let lo = row.iter().position(|&m| m > 0.0).unwrap_or(n);
            let hi = row.iter().rposition(|&m| m > 0.0).map_or(lo, |i| i + 1);
            support.push((lo, hi.max(lo)));
        }
        Self { aggregate: vec![0.0; n], x, samples, support }
    }

    pub(crate) fn points(&self) -> &[f64] {
        &self.x
    }

    /// The centroid for the activations `w` (one per set), or `None` if the sampled aggregate is
    /// zero everywhere (scikit-fuzzy raises `EmptyMembershipError` there).
    pub(crate) fn centroid(&mut self, w: &[f64]) -> Option<f64> {
        let n = self.x.len();
        self.aggregate.fill(0.0);
        let (mut lo, mut hi) = (n, 0);
        for (k, (&wk, &(s0, s1))) in w.iter().zip(&self.support).enumerate() {
            if wk <= 0.0 || s0 >= s1 {
                continue;
            }
            lo = lo.min(s0);
            hi = hi.max(s1);
            let row = &self.samples[k * n + s0..k * n + s1];
            for (a, &m) in self.aggregate[s0..s1].iter_mut().zip(row) {
                *a = a.max(wk.min(m));
            }
        }
        if lo >= hi {
            return None;
        }
        // Pieces touching a non-zero sample: from (lo - 1, lo) to (hi - 1, hi).
        let (first, last) = (lo.max(1), hi.min(n - 1));
        let (mut area, mut moment) = (0.0, 0.0);
        for i in first..=last {
            let (a, m) = piece(self.x[i - 1], self.aggregate[i - 1], self.x[i], self.aggregate[i]);
            area += a;
            moment += m;
        }
        (area > 0.0).then(|| moment / area)
    }
}

/// The exact centroid of the clipped, max-aggregated output sets.
#[derive(Debug, Clone)]
pub(crate) struct ExactCentroid {
    universe: Universe,
    sets: Vec<MembershipFn>,
    /// The universe's bounds and every set vertex inside it, sorted.
    vertices: Vec<f64>,
    /// Work buffer: `vertices` plus the level points of one evaluation (capacity reserved).
    breaks: Vec<f64>,
    /// Work buffer: (value at the piece's left end, slope) of each set on one piece.
    lines: Vec<(f64, f64)>,
}

impl ExactCentroid {
    pub(crate) fn new(universe: Universe, sets: &[MembershipFn]) -> Self {
        let mut vertices = vec![universe.min(), universe.max()];
        for mf in sets {
            let (v, n) = mf.vertices();
            vertices.extend(v[..n].iter().filter(|&&p| universe.min() < p && p < universe.max()));
        }
        vertices.sort_unstable_by(f64::total_cmp);
        vertices.dedup();
        Self {
            universe,
            breaks: Vec::with_capacity(vertices.len() + 2 * sets.len()),
            lines: Vec::with_capacity(sets.len() + 1),
            vertices,
            sets: sets.to_vec(),
        }
    }

    /// The centroid for the activations `w`, or `None` if the aggregate has zero area.
    pub(crate) fn centroid(&mut self, w: &[f64]) -> Option<f64> {
        let (min, max) = (self.universe.min(), self.universe.max());
        self.breaks.clear();
        self.breaks.extend_from_slice(&self.vertices);
        for (mf, &wk) in self.sets.iter().zip(w) {
            if wk > 0.0 && wk < 1.0 {
                for p in mf.level_points(wk) {
                    if min < p && p < max {
                        self.breaks.push(p);
                    }
                }
            }
        }
        // In place: sorting a slice does not allocate.
        self.breaks.sort_unstable_by(f64::total_cmp);
        let (mut area, mut moment) = (0.0, 0.0);
        for i in 1..self.breaks.len() {
            let (p, q) = (self.breaks[i - 1], self.breaks[i]);
            if q.partial_cmp(&p) != Some(std::cmp::Ordering::Greater) {
                continue;
            }
            // Each clipped set is linear on (p, q): sample it at two interior points (which
            // also avoids the jump of a shoulder at a vertex) and extend to the ends.
            let (m1, m2) = (p + (q - p) / 3.0, p + 2.0 * (q - p) / 3.0);
            self.lines.clear();
            for (mf, &wk) in self.sets.iter().zip(w) {
                if wk <= 0.0 {
                    continue;
                }
                let (g1, g2) = (wk.min(mf.degree(m1)), wk.min(mf.degree(m2)));
                if g1 <= 0.0 && g2 <= 0.0 {
                    continue;
                }
                let (yp, yq) = (2.0 * g1 - g2, 2.0 * g2 - g1);
                self.lines.push((yp, (yq - yp) / (q - p)));
            }
            if self.lines.is_empty() {
                continue;
            }
            self.lines.push((0.0, 0.0));
            let (a, m) = envelope(&self.lines, p, q);
            area += a;
            moment += m;
        }
        (area > 0.0).then(|| moment / area)
    }
}

/// Area and first moment over `[p, q]` of the upper envelope of the lines `y = y_p + s (x - p)`.
/// Walking right, the envelope only ever switches to a steeper line, so there are at most as
/// many switches as lines.
fn envelope(lines: &[(f64, f64)], p: f64, q: f64) -> (f64, f64) {
    let at = |j: usize, x: f64| lines[j].0 + lines[j].1 * (x - p);
    let mut cur = 0;
    for j in 1..lines.len() {
        if (lines[j].0, lines[j].1) > (lines[cur].0, lines[cur].1) {
            cur = j;
        }
    }
    let (mut x, mut area, mut moment) = (p, 0.0, 0.0);
    loop {
        let (fc, sc) = (at(cur, x), lines[cur].1);
        let mut next: Option<(usize, f64)> = None;
        for (j, &(_, sj)) in lines.iter().enumerate() {
            if sj > sc {
                let xc = x + ((fc - at(j, x)) / (sj - sc)).max(0.0);
                let better = match next {
                    None => true,
                    Some((nj, nx)) => xc < nx || (xc == nx && sj > lines[nj].1),
                };
                if xc < q && better {
                    next = Some((j, xc));
                }
            }
        }
        let end = next.map_or(q, |(_, xc)| xc);
        let (a, m) = piece(x, fc.max(0.0), end, at(cur, end).max(0.0));
        area += a;
        moment += m;
        match next {
            Some((j, xc)) => {
                cur = j;
                x = xc;
            }
            None => return (area, moment),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn linspace_and_arange_reproduce_numpy() {
        let u = Universe::NORMALISED;
        let x = Discretisation::Linspace { points: 201 }.points(u).unwrap();
        assert_eq!((x.len(), x[0], x[50], x[100], x[200]), (201, -1.0, -0.5, 0.0, 1.0));
        // np.arange(-1, 1.01, 0.01): 201 points, the last 1.0000000000000018.
        let a = Discretisation::Arange { step: 0.01 }.points(u).unwrap();
        assert_eq!(a.len(), 201);
        assert_eq!(a[200], 1.000_000_000_000_001_8);
        // np.arange(0, 13, 3) = [0, 3, 6, 9, 12]: 12 is beyond 10 + 1.5 and dropped.
        let b = Discretisation::Arange { step: 3.0 }.points(Universe::new(0.0, 10.0).unwrap()).unwrap();
        assert_eq!(b, vec![0.0, 3.0, 6.0, 9.0]);
    }

    #[test]
    fn bad_discretisations_are_refused() {
        let u = Universe::NORMALISED;
        for d in [
            Discretisation::Linspace { points: 1 },
            Discretisation::Linspace { points: MAX_POINTS + 1 },
            Discretisation::Arange { step: 0.0 },
            Discretisation::Arange { step: f64::NAN },
            Discretisation::Arange { step: -0.1 },
            Discretisation::Arange { step: 1e-12 },
            Discretisation::Arange { step: 5.0 },
        ] {
            assert!(matches!(d.points(u), Err(FuzzyError::InvalidDiscretisation { .. })), "{d:?}");
        }
    }

    #[test]
    fn exact_centroid_of_a_clipped_shoulder() {
        // NB = trimf(-1, -1, -0.5) clipped at w: w on [-1, c], then down to 0 at -0.5, with
        // c = -0.5 - 0.5 w. Centroid by hand: rectangle plus triangle.
        let sets = [MembershipFn::triangle(-1.0, -1.0, -0.5), MembershipFn::triangle(-1.0, -0.5, 0.0)];
        let mut e = ExactCentroid::new(Universe::NORMALISED, &sets);
        for w in [0.2, 0.5, 1.0] {
            let c = -0.5 - 0.5 * w;
            let (ar, mr) = (w * (c + 1.0), w * (c + 1.0) * 0.5 * (c - 1.0));
            let at = 0.5 * w * (-0.5 - c);
            let mt = at * (c + (-0.5 - c) / 3.0);
            let expect = (mr + mt) / (ar + at);
            let got = e.centroid(&[w, 0.0]).unwrap();
            assert!((got - expect).abs() < 1e-14, "w = {w}: {got} vs {expect}");
        }
        assert_eq!(e.centroid(&[0.0, 0.0]), None);
        // A symmetric triangle clipped anywhere has its centroid at its peak.
        assert!((e.centroid(&[0.0, 0.3]).unwrap() + 0.5).abs() < 1e-14);
    }

    #[test]
    fn envelope_of_crossing_lines() {
        // max(1 - x, x) on [0, 1]: area 3/4, moment 3/8 (symmetric about 1/2).
        let (a, m) = envelope(&[(1.0, -1.0), (0.0, 1.0), (0.0, 0.0)], 0.0, 1.0);
        assert!((a - 0.75).abs() < 1e-15 && (m - 0.375).abs() < 1e-15, "{a} {m}");
    }

    #[test]
    fn fine_grid_converges_to_exact() {
        let sets: Vec<MembershipFn> =
            crate::LinguisticVariable::standard_five("y").sets().iter().map(|s| s.mf).collect();
        let x = Discretisation::Linspace { points: 100_001 }.points(Universe::NORMALISED).unwrap();
        let mut g = GridCentroid::new(x, &sets);
        let mut e = ExactCentroid::new(Universe::NORMALISED, &sets);
        for w in [
            [0.0, 0.3, 0.7, 0.0, 0.0],
            [0.9, 0.0, 0.0, 0.0, 0.2],
            [0.1, 0.6, 0.35, 0.8, 0.05],
            [0.0, 0.0, 0.0, 0.0, 1.0],
        ] {
            let (ge, ee) = (g.centroid(&w).unwrap(), e.centroid(&w).unwrap());
            assert!((ge - ee).abs() < 1e-8, "{w:?}: grid {ge} exact {ee}");
        }
    }
}
