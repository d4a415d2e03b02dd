//! The exact GP regressor: predictive mean (paper eq 18) and standard deviation, computed as
//! scikit-learn's `GaussianProcessRegressor.predict` does (Rasmussen & Williams 2006,
//! Algorithm 2.1):
//!
//! - `K_* = k(x_*, X)` (no white noise between distinct points),
//! - mean `= y_std * (K_* . alpha) + y_mean` with `alpha = (K + (sigma_n^2 + reg) I)^-1 y`,
//! - `v = L \ K_*^T` with `L` the lower Cholesky factor of `K + (sigma_n^2 + reg) I`,
//! - `var = k(x_*, x_*) - v . v` where `k(x_*, x_*) = c + sigma_n^2` includes the WhiteKernel
//!   (scikit-learn's `kernel_.diag(X)`), clipped at 0, and `std = sqrt(var * y_std^2)`.
//!
//! The weights `alpha` are precomputed (exported from scikit-learn, or computed here for fixed
//! hyperparameters by [`GprModel::fit`]) and used as stored, so the mean is reproduced
//! bit-for-bit from the file. The factor `L` is recomputed at construction from the training
//! inputs and the kernel, and checked: `(K + (sigma_n^2 + reg) I) alpha` must reproduce `y`.
//! Prediction evaluates the kernel row and, for the std, the certified variance table of
//! [`crate::table`] (O(degree^2), stored in version 3 model files), the certified truncated
//! eigenbasis of [`crate::spectral`] (O(r n), built at load when there is no table) or one
//! O(n^2) forward substitution, into preallocated scratch: the first whose certificate holds.
//! A model with a std table also gets the certified mean table of [`crate::mean_table`] (built
//! at load from the weights, a few ms): inside its region the mean is the table's,
//! O(degree^2) instead of the O(n) kernel row, within its bound (at most
//! [`crate::mean_table::MEAN_TABLE_TOLERANCE`], 2.8e-10 for the bundled model) of the sum above,
//! and with both tables a query needs no kernel row at all; elsewhere, and without a table, the
//! mean is the sum, reproduced bit for bit from the file.

use nalgebra::DMatrix;

use crate::error::{GprError, PredictError};
use crate::estimate::{ActivationModel, FallbackPolicy, TrainingBox};
use crate::kernel::{Kernel, MAX_INPUTS};
use crate::linalg::{
    check_finite, check_non_negative, check_packed_factor, cholesky_in_place, dot,
    forward_substitute, pack_lower_rows, packed_len,
};
use crate::mean_table::{MeanTable, rkhs_norm};
use crate::meta::{ModelMeta, OutputNormalization};
use crate::points::{ScaledPoints, noise_floor_std};
use crate::spectral::{PROBES, STD_CERTIFICATE_RELATIVE, Spectral};
use crate::table::{StdTable, TableLayout, std_interval};

/// Training points evaluated per block of the kernel row (stack buffer in `predict_mean`).
const BLOCK: usize = 32;

/// Everything an exact model is made of, as exported from scikit-learn or read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactParts {
    /// The fitted kernel (`kernel_`).
    pub kernel: Kernel,
    /// Number of inputs `d`.
    pub n_inputs: usize,
    /// Training inputs, row-major `n x d`, raw units (`X_train_`).
    pub x_train: Vec<f64>,
    /// Training targets after normalization (`y_train_`).
    pub y_train: Vec<f64>,
    /// `(K + (sigma_n^2 + reg) I)^-1 y_train` (`alpha_`).
    pub alpha: Vec<f64>,
    /// Target normalization.
    pub output: OutputNormalization,
    /// The diagonal regularization added when fitting (scikit-learn's `alpha` parameter).
    pub regularization: f64,
    /// Names, units, provenance.
    pub meta: ModelMeta,
}

/// An exact GP regressor ready to predict.
#[derive(Debug, Clone)]
pub struct GprModel {
    parts: ExactParts,
    /// The training inputs divided by the length scales.
    x_scaled: ScaledPoints,
    training_box: TrainingBox,
    policy: FallbackPolicy,
    /// Lower Cholesky factor of `K + (sigma_n^2 + reg) I`, packed row-major: row `i` holds its
    /// `i + 1` entries `L[i][0..=i]`.
    cholesky: Vec<f64>,
    /// The certified low-rank std, when the spectrum allows it (built at load when the file has
    /// no table, or on request).
    spectral: Option<Spectral>,
    /// The certified variance table, when the model has one (boxed: most of a model's size
    /// would otherwise sit inline in `AnyModel`).
    table: Option<Box<StdTable>>,
    /// Whether [`Self::predict_mean_std`] uses the table.
    table_enabled: bool,
    /// The certified mean table, when the model has one (built with the std table).
    mean_table: Option<Box<MeanTable>>,
    /// Whether the predictions' mean comes from the mean table.
    mean_table_enabled: bool,
    /// An upper bound on the normalized mean's RKHS norm `sqrt(alpha^T K alpha)`.
    rkhs_norm: f64,
    /// Queries whose std no faster certificate could vouch for (computed with `L` instead).
    exact_fallbacks: u64,
    /// `n` values: the kernel row, then `L \ K_*^T` in place.
    scratch: Vec<f64>,
}

/// How an exact model computes its predictive std.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StdMethod {
    /// Forward substitution with the Cholesky factor, O(n^2) per query.
    Cholesky,
    /// The `rank` leading eigenvectors of `K` with a certified error bound, O(rank n) per query;
    /// a query whose bound exceeds [`crate::spectral::STD_CERTIFICATE_RELATIVE`] times the prior
    /// std is computed with the Cholesky factor.
    Eigen {
        /// Number of eigenvectors.
        rank: usize,
    },
    /// The piecewise Chebyshev table of the variance over the widened training box
    /// ([`crate::table`]), O(degree^2) per query, with the same certificate tolerance; queries
    /// outside it (or where its bound fails) use the far-field bound, the eigenbasis if the
    /// model has one, else the Cholesky factor.
    Table {
        /// Interpolation degree per axis.
        degree: usize,
        /// Cells per axis.
        cells: [usize; 2],
    },
}

/// Packs the lower triangle of a row-major `n x n` matrix, checking that the strict upper
/// triangle is zero.
pub fn pack_lower(full: &[f64], n: usize) -> Result<Vec<f64>, GprError> {
    if full.len() != n * n {
        return Err(GprError::Length {
            field: "cholesky_lower",
            expected: n * n,
            found: full.len(),
        });
    }
    let mut packed = Vec::with_capacity(packed_len(n));
    for i in 0..n {
        packed.extend_from_slice(&full[i * n..i * n + i + 1]);
        for j in i + 1..n {
            let v = full[i * n + j];
            if v != 0.0 {
                return Err(GprError::NotLowerTriangular {
                    row: i,
                    col: j,
                    value: v,
                });
            }
        }
    }
    Ok(packed)
}

impl GprModel {
    /// Validates the parts (dimensions, finiteness), factorizes `K + (sigma_n^2 + reg) I`,
    /// checks that the weights solve it for `y_train`, prepares the std evaluation (the certified
    /// eigenbasis) and allocates the prediction scratch. O(n^3): about 1.5 s for n = 1000, the
    /// eigendecomposition; [`Self::precompute_std_table`] then makes the file load in
    /// milliseconds.
    pub fn new(parts: ExactParts) -> Result<Self, GprError> {
        let mut model = Self::factorized(parts)?;
        model.build_eigenbasis();
        Ok(model)
    }

    /// [`Self::new`] with a stored std table instead of the eigenbasis (a version 3 file): the
    /// table's layout and certified bound are checked against the kernel, and the table
    /// against the exact std at one point of each cell; no eigendecomposition. O(n^3 / 3)
    /// flops for the factor (blocked: about 20 ms for n = 1000).
    pub fn with_std_table(
        parts: ExactParts,
        layout: TableLayout,
        coefficients: Vec<f64>,
    ) -> Result<Self, GprError> {
        let mut model = Self::factorized(parts)?;
        if model.parts.n_inputs != 2 {
            return Err(GprError::StdTableLayout {
                field: "region",
                detail: format!(
                    "a std table needs a model of two inputs, this one has {}",
                    model.parts.n_inputs
                ),
            });
        }
        let table = StdTable::new(
            layout,
            coefficients,
            &model.parts.kernel,
            model.std_tolerance(),
        )?;
        model.check_std_table(&table)?;
        model.table = Some(Box::new(table));
        model.table_enabled = true;
        model.build_mean_table()?;
        Ok(model)
    }

    /// The validated parts, the factor and the weights' check.
    fn factorized(parts: ExactParts) -> Result<Self, GprError> {
        let d = parts.n_inputs;
        let x_scaled = ScaledPoints::new(&parts.kernel, "x_train", &parts.x_train, d)?;
        let n = x_scaled.len();
        for (field, v) in [("y_train", &parts.y_train), ("alpha", &parts.alpha)] {
            if v.len() != n {
                return Err(GprError::Length {
                    field,
                    expected: n,
                    found: v.len(),
                });
            }
            check_finite(field, v)?;
        }
        parts.output.validate()?;
        check_non_negative("regularization", parts.regularization)?;
        parts.meta.validate(d)?;

        let training_box = TrainingBox::of_rows(&parts.x_train, d);
        let mut model = Self {
            x_scaled,
            training_box,
            policy: FallbackPolicy::default(),
            cholesky: Vec::new(),
            spectral: None,
            table: None,
            table_enabled: false,
            mean_table: None,
            mean_table_enabled: false,
            rkhs_norm: f64::NAN,
            exact_fallbacks: 0,
            scratch: vec![0.0; n],
            parts,
        };
        // One n x n matrix: the lower triangle of K + s2 I, whose residual against the weights is
        // taken before it is factorized in place.
        let s2 = model.noise_variance();
        let mut a = model.kernel_matrix_lower();
        for i in 0..n {
            a[(i, i)] += s2;
        }
        let residuals = symmetric_lower_residuals(&a, &model.parts.alpha, &model.parts.y_train);
        model.rkhs_norm = rkhs_norm(
            &model.parts.alpha,
            &model.parts.y_train,
            &residuals,
            s2,
            model.parts.kernel.amplitude(),
        );
        if !cholesky_in_place(&mut a) {
            return Err(GprError::NotPositiveDefinite {
                what: "K + (noise_level + regularization) I",
            });
        }
        model.cholesky = pack_lower_rows(&a);
        drop(a);
        check_weights(
            &residuals,
            &model.cholesky,
            &model.parts.alpha,
            &model.parts.y_train,
        )?;
        Ok(model)
    }

    /// The lower triangle (diagonal included) of `K`, column-major; the strict upper triangle
    /// is zero. Half the kernel evaluations of [`Self::kernel_matrix`].
    fn kernel_matrix_lower(&self) -> DMatrix<f64> {
        let n = self.x_scaled.len();
        let mut k = DMatrix::zeros(n, n);
        let family = self.parts.kernel.family();
        let amplitude = self.parts.kernel.amplitude();
        for i in 0..n {
            let col = &mut k.column_mut(i);
            let col = &mut col.as_mut_slice()[i..];
            self.x_scaled
                .correlations(family, &self.x_scaled.point(i), i, col);
            for v in col.iter_mut() {
                *v *= amplitude;
            }
        }
        k
    }

    /// The certificate tolerance on the normalized std (the eigenbasis's and the table's).
    fn std_tolerance(&self) -> f64 {
        STD_CERTIFICATE_RELATIVE * self.parts.kernel.prior_variance().sqrt()
    }

    /// Compares a table with the exact (Cholesky) std at its check points: each must be within
    /// the certificate tolerance. A table of another model, another kernel or shifted cells is
    /// off by orders of magnitude more.
    fn check_std_table(&mut self, table: &StdTable) -> Result<(), GprError> {
        let tolerance = self.std_tolerance();
        for (point, q) in table.check_points().iter().enumerate() {
            self.kernel_row_into_scratch(q);
            let exact = self.cholesky_variance().max(0.0).sqrt();
            let found = table.std(q);
            let ok = found.is_some_and(|t| (t - exact).abs() <= tolerance);
            if !ok {
                let l = self.x_scaled.length_scale();
                return Err(GprError::StdTableMismatch {
                    point,
                    x: [q[0] * l[0], q[1] * l[1]],
                    table: found.unwrap_or(f64::NAN),
                    exact,
                    tolerance,
                });
            }
        }
        Ok(())
    }

    /// Builds the certified variance table ([`crate::table`]) from the exact std, so that the
    /// model's file (version 3) stores it and loads without an eigendecomposition, and uses it
    /// from now on. Returns whether the model has a table: RBF kernels of two inputs with white
    /// noise do (when a degree up to [`crate::table::MAX_DEGREE`] meets the tolerance), others
    /// keep the eigenbasis or the Cholesky factor. About `cells (degree + 1)^2` exact
    /// evaluations: 2 s for the bundled 1000-point model.
    pub fn precompute_std_table(&mut self) -> Result<bool, GprError> {
        if self.table.is_some() {
            return Ok(true);
        }
        if self.parts.n_inputs != 2 {
            return Ok(false);
        }
        let tolerance = self.std_tolerance();
        let Some(layout) = StdTable::plan(
            &self.parts.kernel,
            self.training_box.min(),
            self.training_box.max(),
            tolerance,
        ) else {
            return Ok(false);
        };
        let kernel = self.parts.kernel.clone();
        let built = StdTable::build(layout, &kernel, tolerance, |q| {
            self.kernel_row_into_scratch(q);
            self.cholesky_variance()
        });
        let table = match built {
            Ok(t) => t,
            // The planned degree assumed coefficient sums of a few prior variances; larger
            // ones leave the model without a table rather than failing.
            Err(GprError::StdTableUncertified { .. }) => return Ok(false),
            Err(e) => return Err(e),
        };
        self.check_std_table(&table)?;
        self.table = Some(Box::new(table));
        self.table_enabled = true;
        self.build_mean_table()?;
        Ok(true)
    }

    /// Builds the certified mean table ([`crate::mean_table`]) from the weights, and uses it
    /// from now on (a model loaded with a std table, or given one by
    /// [`Self::precompute_std_table`], has it already). Returns whether the model has a mean
    /// table: RBF kernels of two inputs do when its bound meets
    /// [`crate::mean_table::MEAN_TABLE_TOLERANCE`]. `Err` if the table disagrees with the exact
    /// mean by more than its bound at one point of a cell (never expected). About
    /// `cells (degree + 1) n` exponentials and one matrix product: a few ms for n = 1000.
    pub fn build_mean_table(&mut self) -> Result<bool, GprError> {
        if self.mean_table.is_some() {
            return Ok(true);
        }
        let Some(table) = MeanTable::build(
            &self.parts.kernel,
            &self.x_scaled,
            &self.parts.alpha,
            &self.parts.output,
            self.rkhs_norm,
            self.training_box.min(),
            self.training_box.max(),
        ) else {
            return Ok(false);
        };
        for (point, q) in table.check_points().iter().enumerate() {
            let exact = self.fill_kernel_row(q);
            let found = table.mean(q);
            if !found.is_some_and(|t| (t - exact).abs() <= table.bound()) {
                let l = self.x_scaled.length_scale();
                return Err(GprError::MeanTableMismatch {
                    point,
                    x: [q[0] * l[0], q[1] * l[1]],
                    table: found.unwrap_or(f64::NAN),
                    exact,
                    bound: table.bound(),
                });
            }
        }
        self.mean_table = Some(Box::new(table));
        self.mean_table_enabled = true;
        Ok(true)
    }

    /// Uses the mean table (when the model has one) or not: without it, every mean is the
    /// exact sum of eq 18 over the kernel row (the reference the benches compare with).
    pub fn set_mean_table_enabled(&mut self, enabled: bool) {
        self.mean_table_enabled = enabled;
    }

    /// The mean table's layout, if the model has one and uses it.
    pub fn mean_table_layout(&self) -> Option<&TableLayout> {
        match &self.mean_table {
            Some(t) if self.mean_table_enabled => Some(t.layout()),
            _ => None,
        }
    }

    /// The mean table's certified bound on the mean's error inside its region, in output units
    /// (for the bundled model, activation), if the model has one and uses it.
    pub fn mean_table_bound(&self) -> Option<f64> {
        match &self.mean_table {
            Some(t) if self.mean_table_enabled => Some(t.bound()),
            _ => None,
        }
    }

    /// An upper bound on the RKHS norm `sqrt(alpha^T K alpha)` of the normalized mean (from
    /// which the mean table's bound follows).
    pub fn mean_rkhs_norm(&self) -> f64 {
        self.rkhs_norm
    }

    /// Uses the table (when the model has one) or not: without it, the std comes from the
    /// eigenbasis (if built, see [`Self::build_eigenbasis`]) or the Cholesky factor, as before
    /// tables existed (the reference the benches compare with).
    pub fn set_std_table_enabled(&mut self, enabled: bool) {
        self.table_enabled = enabled;
    }

    /// Builds the certified eigenbasis if the model has none (a model loaded with a table
    /// skips it): O(n^3), about 1.5 s for n = 1000. Returns whether the spectrum allows one.
    pub fn build_eigenbasis(&mut self) -> bool {
        if self.spectral.is_none() {
            let k = self.kernel_matrix();
            let probes = self.probe_rows();
            self.spectral = Spectral::build(
                &k,
                self.noise_variance(),
                self.parts.kernel.prior_variance(),
                &probes,
            );
        }
        self.spectral.is_some()
    }

    /// The stored table's layout and coefficients, if the model has a table.
    pub fn std_table(&self) -> Option<(&TableLayout, &[f64])> {
        self.table.as_ref().map(|t| (t.layout(), t.coefficients()))
    }

    /// The table's certified bound on the normalized variance (inside its region, before the
    /// per-query location term), if the model has a table.
    pub fn std_table_bound(&self) -> Option<f64> {
        self.table.as_ref().map(|t| t.bound())
    }

    /// `sigma^2 = noise_level + regularization`, the diagonal added to `K`.
    fn noise_variance(&self) -> f64 {
        self.parts.kernel.noise_level() + self.parts.regularization
    }

    /// The kernel row `c * base(x, X)` at the query (already divided by the length scales),
    /// into `out` (length n).
    fn kernel_row(&self, q: &[f64; MAX_INPUTS], out: &mut [f64]) {
        kernel_row(&self.parts.kernel, &self.x_scaled, q, out);
    }

    /// `K = c * base(X, X)` (no noise), computed as the kernel rows of queries are, so it is
    /// exactly symmetric and the diagonal is exactly `c`.
    fn kernel_matrix(&self) -> DMatrix<f64> {
        let n = self.x_scaled.len();
        let mut k = DMatrix::zeros(n, n);
        for i in 0..n {
            // Column i of the symmetric matrix is contiguous in nalgebra's column-major storage.
            self.kernel_row(&self.x_scaled.point(i), k.column_mut(i).as_mut_slice());
        }
        k
    }

    /// Kernel rows at [`PROBES`] points of a Halton sequence in the training box widened by half
    /// its width on each side (used to choose the eigenbasis rank).
    fn probe_rows(&self) -> Vec<Vec<f64>> {
        const PRIMES: [usize; MAX_INPUTS] = [2, 3, 5, 7, 11, 13, 17, 19];
        let d = self.parts.n_inputs;
        let (lo, hi) = (self.training_box.min(), self.training_box.max());
        let length_scale = self.x_scaled.length_scale();
        (0..PROBES)
            .map(|i| {
                let mut q = [0.0; MAX_INPUTS];
                for j in 0..d {
                    let width = hi[j] - lo[j];
                    let x = lo[j] - 0.5 * width + 2.0 * width * halton(i + 1, PRIMES[j]);
                    q[j] = x / length_scale[j];
                }
                let mut row = vec![0.0; self.x_scaled.len()];
                self.kernel_row(&q, &mut row);
                row
            })
            .collect()
    }

    /// Checks that a Cholesky factor from elsewhere (scikit-learn's `L_`, a version 1 model
    /// file), packed row-major, factors this model's `K + (sigma_n^2 + reg) I`: length,
    /// finiteness, positive diagonal, and `|L L^T - K - sigma^2 I| <= 1e-9 (c + sigma^2)`
    /// entrywise (a backward-stable factorization is within `n u (c + sigma^2)`; a factor of
    /// another model or of a misread kernel is off by O(c)). O(n^3 / 6).
    pub fn check_cholesky_factor(&self, packed: &[f64]) -> Result<(), GprError> {
        let n = self.x_scaled.len();
        check_packed_factor("cholesky_lower", packed, n)?;
        let s2 = self.noise_variance();
        let tolerance = 1e-9 * (self.parts.kernel.amplitude() + s2);
        let mut row = vec![0.0; n];
        for i in 0..n {
            self.kernel_row(&self.x_scaled.point(i), &mut row);
            row[i] += s2;
            let li = &packed[packed_len(i)..packed_len(i) + i + 1];
            for (j, &kij) in row.iter().enumerate().take(i + 1) {
                let lj = &packed[packed_len(j)..packed_len(j) + j + 1];
                let residual = (dot(&li[..=j], lj) - kij).abs();
                if residual.is_nan() || residual > tolerance {
                    return Err(GprError::FactorMismatch {
                        row: i,
                        col: j,
                        residual,
                        tolerance,
                    });
                }
            }
        }
        Ok(())
    }

    /// Fits the weights for fixed hyperparameters, as scikit-learn's `fit` with
    /// `optimizer=None` does: `L = cholesky(K + (noise + reg) I)`, `alpha = L^T \ (L \ y)`,
    /// with `y` normalized when `normalize_y`. `x` is row-major `n x d`.
    pub fn fit(
        kernel: Kernel,
        n_inputs: usize,
        x: Vec<f64>,
        y: &[f64],
        normalize_y: bool,
        regularization: f64,
        meta: ModelMeta,
    ) -> Result<Self, GprError> {
        kernel.check_inputs(n_inputs)?;
        if x.is_empty() {
            return Err(GprError::Empty { field: "x_train" });
        }
        let n = x.len() / n_inputs;
        if x.len() != n * n_inputs {
            return Err(GprError::Length {
                field: "x_train",
                expected: (n + 1) * n_inputs,
                found: x.len(),
            });
        }
        if y.len() != n {
            return Err(GprError::Length {
                field: "y",
                expected: n,
                found: y.len(),
            });
        }
        check_finite("x_train", &x)?;
        check_finite("y", y)?;
        check_non_negative("regularization", regularization)?;
        let output = if normalize_y {
            OutputNormalization::of_targets(y)
        } else {
            OutputNormalization::IDENTITY
        };
        let y_train: Vec<f64> = y
            .iter()
            .map(|v| (v - output.y_mean) / output.y_std)
            .collect();
        let rows: Vec<&[f64]> = x.chunks_exact(n_inputs).collect();
        let diag = kernel.amplitude() + kernel.noise_level() + regularization;
        let k = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                diag
            } else {
                kernel.cross(rows[i], rows[j])
            }
        });
        let chol = k.cholesky().ok_or(GprError::NotPositiveDefinite {
            what: "K + noise I",
        })?;
        let alpha = chol.solve(&nalgebra::DVector::from_column_slice(&y_train));
        drop(chol);
        Self::new(ExactParts {
            kernel,
            n_inputs,
            x_train: x,
            y_train,
            alpha: alpha.as_slice().to_vec(),
            output,
            regularization,
            meta,
        })
    }

    /// The parts the model was built from.
    pub fn parts(&self) -> &ExactParts {
        &self.parts
    }

    /// The kernel.
    pub fn kernel(&self) -> &Kernel {
        &self.parts.kernel
    }

    /// Number of training points.
    pub fn n_train(&self) -> usize {
        self.x_scaled.len()
    }

    /// Names, units and provenance.
    pub fn meta(&self) -> &ModelMeta {
        &self.parts.meta
    }

    /// Mutable provenance (e.g. to add training details before saving).
    pub fn meta_mut(&mut self) -> &mut ModelMeta {
        &mut self.parts.meta
    }

    /// The smallest std the model can predict: the white noise, in output units.
    pub fn noise_floor_std(&self) -> f64 {
        noise_floor_std(&self.parts.kernel, &self.parts.output)
    }

    /// Sets when estimates are flagged as outside the training data.
    pub fn set_fallback_policy(&mut self, policy: FallbackPolicy) -> Result<(), GprError> {
        policy.validate(self.noise_floor_std())?;
        self.policy = policy;
        Ok(())
    }

    /// The predictive mean at `x` (eq 18), without allocating: the mean table's inside its
    /// region (within [`Self::mean_table_bound`]), otherwise [`Self::predict_mean_exact`]'s.
    pub fn predict_mean(&self, x: &[f64]) -> Result<f64, PredictError> {
        let q = self.x_scaled.query(x)?;
        if let Some(mean) = self.table_mean(&q) {
            return Ok(mean);
        }
        Ok(self.exact_mean(&q))
    }

    /// The predictive mean at `x` (eq 18) by the kernel row, whether the model has a mean table
    /// or not (the reference the table is certified against), without allocating.
    pub fn predict_mean_exact(&self, x: &[f64]) -> Result<f64, PredictError> {
        let q = self.x_scaled.query(x)?;
        Ok(self.exact_mean(&q))
    }

    /// The mean table's mean at scaled `q`, if the model uses one and `q` lies in its region.
    #[inline]
    fn table_mean(&self, q: &[f64; MAX_INPUTS]) -> Option<f64> {
        match &self.mean_table {
            Some(t) if self.mean_table_enabled => t.mean(q),
            _ => None,
        }
    }

    /// The exact mean at scaled `q`, summed in blocks on the stack.
    fn exact_mean(&self, q: &[f64; MAX_INPUTS]) -> f64 {
        let alpha = &self.parts.alpha;
        let mut acc = [0.0; BLOCK];
        self.x_scaled
            .correlation_blocks::<BLOCK>(self.parts.kernel.family(), q, |start, k| {
                for ((a, &kv), &w) in acc.iter_mut().zip(k).zip(&alpha[start..start + k.len()]) {
                    *a += kv * w;
                }
            });
        let s: f64 = acc.iter().sum::<f64>() * self.parts.kernel.amplitude();
        self.parts.output.y_std * s + self.parts.output.y_mean
    }

    /// The predictive mean and std at `x`, using the preallocated scratch (no allocation).
    ///
    /// The mean is [`Self::predict_mean`]'s (the mean table's inside its region). The std comes
    /// from the first certified method that holds for `x` ([`Self::std_method`]): the variance
    /// table (and, outside it, the far-field bound), the eigenbasis, and otherwise the Cholesky
    /// factor. When both tables cover `x`, no kernel row is evaluated.
    pub fn predict_mean_std(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError> {
        let q = self.x_scaled.query(x)?;
        let y_std = self.parts.output.y_std;
        let table_mean = self.table_mean(&q);
        let table_std = match &self.table {
            Some(t) if self.table_enabled => t.std(&q),
            _ => None,
        };
        if let (Some(mean), Some(sd)) = (table_mean, table_std) {
            return Ok((mean, sd * y_std));
        }
        let exact_mean = self.fill_kernel_row(&q);
        let mean = table_mean.unwrap_or(exact_mean);
        if let Some(sd) = table_std {
            return Ok((mean, sd * y_std));
        }
        if self.table_enabled && self.table.is_some() {
            // Far from the data: q = k^T (K + s2 I)^-1 k <= |k|^2 / s2 (K is positive
            // semidefinite), so the variance lies in [prior - |k|^2 / s2, prior].
            let kk = dot(&self.scratch, &self.scratch)
                * (1.0 + 4.0 * self.scratch.len() as f64 * f64::EPSILON);
            let half = 0.5 * kk / self.noise_variance();
            let (sd, err) = std_interval(self.parts.kernel.prior_variance() - half, half);
            if err <= self.std_tolerance() {
                return Ok((mean, sd * y_std));
            }
        }
        if let Some(spectral) = &mut self.spectral
            && let Some(sd) = spectral.std(&self.scratch)
        {
            return Ok((mean, sd * y_std));
        }
        if self.spectral.is_some() || (self.table_enabled && self.table.is_some()) {
            self.exact_fallbacks += 1;
        }
        Ok((mean, self.cholesky_std()))
    }

    /// The predictive mean and std at `x` with the mean by the kernel row and the std from the
    /// Cholesky factor, whatever the tables and [`Self::std_method`] are (the reference the
    /// tables and the eigenbasis are certified against). No allocation.
    pub fn predict_mean_std_exact(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError> {
        let q = self.x_scaled.query(x)?;
        let mean = self.fill_kernel_row(&q);
        Ok((mean, self.cholesky_std()))
    }

    /// How the std is computed (chosen at construction from the kernel's spectrum).
    pub fn std_method(&self) -> StdMethod {
        match (&self.table, &self.spectral) {
            (Some(t), _) if self.table_enabled => StdMethod::Table {
                degree: t.layout().degree,
                cells: t.layout().cells,
            },
            (_, Some(s)) => StdMethod::Eigen { rank: s.rank() },
            _ => StdMethod::Cholesky,
        }
    }

    /// How many queries of [`Self::predict_mean_std`] fell back from the table or the
    /// eigenbasis to the Cholesky factor because no certified bound held.
    pub fn exact_fallbacks(&self) -> u64 {
        self.exact_fallbacks
    }

    /// Fills the scratch with the kernel row at the scaled query and returns the mean.
    #[inline]
    fn fill_kernel_row(&mut self, q: &[f64; MAX_INPUTS]) -> f64 {
        let p = &self.parts;
        kernel_row(&p.kernel, &self.x_scaled, q, &mut self.scratch);
        p.output.y_std * dot(&self.scratch, &p.alpha) + p.output.y_mean
    }

    /// The std from the kernel row in the scratch, by forward substitution (destroys the row).
    #[inline]
    fn cholesky_std(&mut self) -> f64 {
        let var = self.cholesky_variance().max(0.0);
        let y_std = self.parts.output.y_std;
        (var * (y_std * y_std)).sqrt()
    }

    /// The normalized variance `prior - |L \ k_*|^2` from the kernel row in the scratch, not
    /// clipped (destroys the row).
    #[inline]
    fn cholesky_variance(&mut self) -> f64 {
        // v = L \ K_*^T, in place (v_i depends on k_i and v_0..v_{i-1} only).
        let vv = forward_substitute(&self.cholesky, &mut self.scratch);
        self.parts.kernel.prior_variance() - vv
    }

    /// The kernel row at scaled `q` into the scratch.
    fn kernel_row_into_scratch(&mut self, q: &[f64; MAX_INPUTS]) {
        kernel_row(&self.parts.kernel, &self.x_scaled, q, &mut self.scratch);
    }
}

impl ActivationModel for GprModel {
    fn n_inputs(&self) -> usize {
        self.parts.n_inputs
    }
    fn predict_mean(&self, x: &[f64]) -> Result<f64, PredictError> {
        GprModel::predict_mean(self, x)
    }
    fn predict_mean_std(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError> {
        GprModel::predict_mean_std(self, x)
    }
    fn training_box(&self) -> &TrainingBox {
        &self.training_box
    }
    fn fallback_policy(&self) -> &FallbackPolicy {
        &self.policy
    }
}

/// The kernel row `c * base(q, X)` for all `out.len()` training points (`q` scaled).
#[inline(always)]
fn kernel_row(kernel: &Kernel, x_scaled: &ScaledPoints, q: &[f64; MAX_INPUTS], out: &mut [f64]) {
    x_scaled.correlations(kernel.family(), q, 0, out);
    let amplitude = kernel.amplitude();
    for v in out.iter_mut() {
        *v *= amplitude;
    }
}

/// `(A alpha - y)_i` for the symmetric `A` of which `a` holds the lower triangle
/// (column-major: column `j` holds `A[j.., j]`).
fn symmetric_lower_residuals(a: &DMatrix<f64>, alpha: &[f64], y: &[f64]) -> Vec<f64> {
    let n = alpha.len();
    let mut out: Vec<f64> = y.iter().map(|v| -v).collect();
    for j in 0..n {
        let col = &a.column(j);
        let col = &col.as_slice()[j..n];
        // Row j's entries right of the diagonal are column j's below it.
        out[j] += dot(col, &alpha[j..n]);
        let aj = alpha[j];
        for (o, &v) in out[j + 1..].iter_mut().zip(&col[1..]) {
            *o += v * aj;
        }
    }
    out
}

/// Checks `(K + s2 I) alpha = y` (the residuals `(K + s2 I) alpha - y`, computed before the
/// factorization) to a tolerance relative to `|L| |L^T| |alpha| + |y|`, the
/// scale of a backward-stable Cholesky solve's residual (scikit-learn's weights, solved with its
/// own factor of a `K` equal to this one to rounding, stay far below it; weights of another
/// model, a shuffled file or a misread kernel exceed it by orders of magnitude).
fn check_weights(residuals: &[f64], l: &[f64], alpha: &[f64], y: &[f64]) -> Result<(), GprError> {
    let n = alpha.len();
    // t_abs = |L^T| |alpha|.
    let mut t_abs = vec![0.0; n];
    let mut offset = 0;
    for (i, &a) in alpha.iter().enumerate() {
        for j in 0..=i {
            t_abs[j] += l[offset + j].abs() * a.abs();
        }
        offset += i + 1;
    }
    let mut worst = (0.0, 0.0, 0.0);
    offset = 0;
    for i in 0..n {
        let r = residuals[i].abs();
        let row = &l[offset..=offset + i];
        let scale: f64 = row
            .iter()
            .zip(&t_abs[..=i])
            .map(|(a, b)| a.abs() * b)
            .sum::<f64>()
            + y[i].abs();
        let tolerance = 1e-8 * scale.max(f64::MIN_POSITIVE);
        let ratio = r / tolerance;
        if ratio.is_nan() || ratio > worst.0 {
            worst = (ratio, r, tolerance);
        }
        offset += i + 1;
    }
    if worst.0.is_nan() || worst.0 > 1.0 {
        return Err(GprError::InconsistentWeights {
            residual: worst.1,
            tolerance: worst.2,
        });
    }
    Ok(())
}

/// Element `i` (from 1) of the van der Corput sequence in `base` (one coordinate of a Halton
/// point).
fn halton(i: usize, base: usize) -> f64 {
    let (mut f, mut r, mut k) = (1.0, 0.0, i);
    while k > 0 {
        f /= base as f64;
        r += f * (k % base) as f64;
        k /= base;
    }
    r
}
