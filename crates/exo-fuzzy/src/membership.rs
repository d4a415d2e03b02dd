//! Membership functions: triangles and trapezoids, evaluated exactly as scikit-fuzzy 0.5.0's
//! `trimf` and `trapmf` evaluate them (the same comparisons and the same division), so a set
//! sampled on a grid here is bit-identical to scikit-fuzzy's array.

/// A piecewise-linear membership function. Build with [`MembershipFn::triangle`] or
/// [`MembershipFn::trapezoid`]; the parameters are checked when the set joins a
/// [`crate::LinguisticVariable`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MembershipFn {
    /// 0 at `a`, 1 at `b`, 0 at `c` (`a <= b <= c`, `a < c`). `a == b` or `b == c` makes a
    /// shoulder: the degree is 1 at `b` and 0 beyond it, as in `trimf`.
    Triangle {
        /// Left foot.
        a: f64,
        /// Peak.
        b: f64,
        /// Right foot.
        c: f64,
    },
    /// 0 at `a`, 1 on `[b, c]`, 0 at `d` (`a <= b <= c <= d`, `a < d`).
    Trapezoid {
        /// Left foot.
        a: f64,
        /// Start of the core.
        b: f64,
        /// End of the core.
        c: f64,
        /// Right foot.
        d: f64,
    },
}

impl MembershipFn {
    /// A triangle with feet `a`, `c` and peak `b`.
    pub const fn triangle(a: f64, b: f64, c: f64) -> Self {
        Self::Triangle { a, b, c }
    }

    /// A trapezoid with feet `a`, `d` and core `[b, c]`.
    pub const fn trapezoid(a: f64, b: f64, c: f64, d: f64) -> Self {
        Self::Trapezoid { a, b, c, d }
    }

    /// The degree of membership of `x`, in [0, 1]. NaN gives 0 (the engine never passes one).
    pub fn degree(&self, x: f64) -> f64 {
        match *self {
            Self::Triangle { a, b, c } => tri(x, a, b, c),
            Self::Trapezoid { a, b, c, d } => {
                // trapmf: below a and above d 0; left half as trimf(a, b, b), right half as
                // trimf(c, c, d), 1 in between.
                if x < a || x > d {
                    0.0
                } else if x >= c {
                    tri(x, c, c, d)
                } else if x <= b {
                    tri(x, a, b, b)
                } else {
                    1.0
                }
            }
        }
    }

    /// The parameters in order (3 for a triangle, 4 for a trapezoid).
    pub fn params(&self) -> Vec<f64> {
        let (v, n) = self.vertices();
        v[..n].to_vec()
    }

    /// The vertices (where the function may have a kink or a jump) and how many there are.
    pub(crate) fn vertices(&self) -> ([f64; 4], usize) {
        match *self {
            Self::Triangle { a, b, c } => ([a, b, c, c], 3),
            Self::Trapezoid { a, b, c, d } => ([a, b, c, d], 4),
        }
    }

    /// Where the core (degree 1) starts: the sort key of a variable's sets.
    pub(crate) fn core_start(&self) -> f64 {
        match *self {
            Self::Triangle { b, .. } | Self::Trapezoid { b, .. } => b,
        }
    }

    /// The support's bounds `(a, c)` or `(a, d)`.
    pub(crate) fn support(&self) -> (f64, f64) {
        match *self {
            Self::Triangle { a, c, .. } => (a, c),
            Self::Trapezoid { a, d, .. } => (a, d),
        }
    }

    /// The two points where the rising and the falling side reach `level` in (0, 1).
    pub(crate) fn level_points(&self, level: f64) -> [f64; 2] {
        match *self {
            Self::Triangle { a, b, c } => [a + level * (b - a), c - level * (c - b)],
            Self::Trapezoid { a, b, c, d } => [a + level * (b - a), d - level * (d - c)],
        }
    }

    /// Why the parameters are unusable, if they are.
    pub(crate) fn check(&self) -> Result<(), &'static str> {
        let (v, n) = self.vertices();
        let v = &v[..n];
        if v.iter().any(|p| !p.is_finite()) {
            return Err("parameters must be finite");
        }
        if v.windows(2).any(|w| w[0] > w[1]) {
            return Err("parameters must be non-decreasing");
        }
        if v[0] >= v[n - 1] {
            return Err("the support must have positive width");
        }
        Ok(())
    }
}

/// scikit-fuzzy's `trimf` at one point.
fn tri(x: f64, a: f64, b: f64, c: f64) -> f64 {
    if x == b {
        1.0
    } else if a < x && x < b {
        (x - a) / (b - a)
    } else if b < x && x < c {
        (c - x) / (c - b)
    } else {
        0.0
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn triangle_matches_trimf_including_shoulders() {
        let t = MembershipFn::triangle(-1.0, 0.0, 0.5);
        assert_eq!(t.degree(-1.0), 0.0);
        assert_eq!(t.degree(-0.25), 0.75);
        assert_eq!(t.degree(0.0), 1.0);
        assert_eq!(t.degree(0.25), 0.5);
        assert_eq!(t.degree(0.5), 0.0);
        assert_eq!(t.degree(f64::NAN), 0.0);
        let shoulder = MembershipFn::triangle(-1.0, -1.0, -0.5);
        assert_eq!(shoulder.degree(-1.0), 1.0);
        assert_eq!(shoulder.degree(-1.5), 0.0);
        assert_eq!(shoulder.degree(-0.75), 0.5);
    }

    #[test]
    fn trapezoid_matches_trapmf() {
        let t = MembershipFn::trapezoid(0.0, 1.0, 2.0, 4.0);
        let expect = [(-1.0, 0.0), (0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (1.5, 1.0), (2.0, 1.0), (3.0, 0.5), (4.0, 0.0)];
        for (x, mu) in expect {
            assert_eq!(t.degree(x), mu, "x = {x}");
        }
        let left_shoulder = MembershipFn::trapezoid(-1.0, -1.0, -0.5, 0.0);
        assert_eq!(left_shoulder.degree(-1.0), 1.0);
        assert_eq!(left_shoulder.degree(-0.25), 0.5);
    }

    #[test]
    fn check_refuses_bad_parameters() {
        assert!(MembershipFn::triangle(0.0, 0.5, 1.0).check().is_ok());
        assert!(MembershipFn::triangle(0.0, 1.5, 1.0).check().is_err());
        assert!(MembershipFn::triangle(0.0, 0.0, 0.0).check().is_err());
        assert!(MembershipFn::triangle(f64::NAN, 0.0, 1.0).check().is_err());
        assert!(MembershipFn::trapezoid(0.0, 2.0, 1.0, 3.0).check().is_err());
        assert!(MembershipFn::trapezoid(0.0, 1.0, 2.0, f64::INFINITY).check().is_err());
    }

    #[test]
    fn level_points_lie_on_the_sides() {
        for mf in [MembershipFn::triangle(-1.0, 0.2, 0.5), MembershipFn::trapezoid(-1.0, -0.5, 0.3, 0.9)] {
            for level in [0.1, 0.5, 0.9] {
                for x in mf.level_points(level) {
                    assert!((mf.degree(x) - level).abs() < 1e-12, "{mf:?} at {x}");
                }
            }
        }
    }
}
