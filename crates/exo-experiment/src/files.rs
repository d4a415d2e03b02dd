//! The experiments' files: a trial's series as CSV and its spec and measures as JSON, written
//! whole or not at all (temporary file, then rename), and read back on a re-run so a finished
//! trial is not run again. What is read back is an earlier run's output, still bounded: a file
//! over [`MAX_READ_BYTES`] or with a malformed row is an error, never a partial result.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use crate::trial::{Metrics, SERIES_COLUMNS, Series, TrialSpec};

/// The largest file read back, bytes (a 1000 s trial's CSV is about 12 MB).
pub const MAX_READ_BYTES: u64 = 256 << 20;

/// A trial's JSON: what ran, under which inputs, and what it measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrialFile {
    /// The format name, `exo-experiment-trial`.
    pub format: String,
    /// A digest of every input of the trial (spec, configuration, model): a re-run with the same
    /// digest reuses the files.
    pub key: String,
    /// What ran.
    pub spec: TrialSpec,
    /// What it measured.
    pub metrics: Metrics,
}

/// The format name of [`TrialFile`].
pub const TRIAL_FORMAT: &str = "exo-experiment-trial";

/// FNV-1a over `parts` (separated, so `["ab", "c"]` and `["a", "bc"]` differ), as 16 hex digits.
pub fn digest(parts: &[&[u8]]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in part.iter().chain(&[0xff]) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// Writes `bytes` to `path` through a temporary file beside it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    let fail = |e: std::io::Error| ExperimentError::Write { path: path.to_owned(), reason: e.to_string() };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let tmp = path.with_extension("partial");
    let mut f = std::fs::File::create(&tmp).map_err(fail)?;
    f.write_all(bytes).map_err(fail)?;
    f.sync_all().map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(fail)
}

/// What a result was made from: the digest of its inputs, kept beside it so that a re-run reuses
/// the result while the digest is unchanged.
#[derive(Debug, Serialize, serde::Deserialize, PartialEq)]
struct Stamp {
    key: String,
}

/// Whether the stamp at `path` says its result was made from inputs with digest `key`.
pub fn stamp_matches(path: &Path, key: &str) -> bool {
    read_bounded(path).ok().and_then(|t| serde_json::from_str::<Stamp>(&t).ok()).is_some_and(|s| s.key == key)
}

/// Writes the stamp of a result made from inputs with digest `key` (after the result itself).
pub fn write_stamp(path: &Path, key: &str) -> Result<(), ExperimentError> {
    write_json(path, &Stamp { key: key.to_owned() })
}

/// Writes `value` as pretty JSON.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ExperimentError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| ExperimentError::Write { path: path.to_owned(), reason: e.to_string() })?;
    write_atomic(path, format!("{text}\n").as_bytes())
}

/// Reads a whole file of at most [`MAX_READ_BYTES`].
pub fn read_bounded(path: &Path) -> Result<String, ExperimentError> {
    let fail = |reason: String| ExperimentError::Read { path: path.to_owned(), reason };
    let len = std::fs::metadata(path).map_err(|e| fail(e.to_string()))?.len();
    if len > MAX_READ_BYTES {
        return Err(fail(format!("{len} bytes, more than the {MAX_READ_BYTES} a trial file may have")));
    }
    std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))
}

/// The series as CSV, one row per tick, columns [`SERIES_COLUMNS`].
pub fn series_csv(s: &Series) -> String {
    let mut out = String::with_capacity(s.len() * 160 + 200);
    out.push_str(&SERIES_COLUMNS.join(","));
    out.push('\n');
    for i in 0..s.len() {
        let row = s.row(i);
        for (j, v) in row.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            // Enough digits that the figures and the report computed from a re-read file equal
            // those of the run that wrote it.
            out.push_str(&format!("{v:.9e}"));
        }
        out.push('\n');
    }
    out
}

/// Parses [`series_csv`]'s output.
pub fn parse_series_csv(path: &Path, text: &str) -> Result<Series, ExperimentError> {
    let fail = |line: usize, reason: String| ExperimentError::Read {
        path: path.to_owned(),
        reason: format!("line {line}: {reason}"),
    };
    let mut lines = text.lines();
    let header = lines.next().ok_or_else(|| fail(1, "empty file".into()))?;
    if header != SERIES_COLUMNS.join(",") {
        return Err(fail(1, format!("header must be '{}'", SERIES_COLUMNS.join(","))));
    }
    let mut s = Series::default();
    for (k, line) in lines.enumerate() {
        let mut row = [0.0; SERIES_COLUMNS.len()];
        let mut n = 0;
        for field in line.split(',') {
            let v: f64 = field.trim().parse().map_err(|_| fail(k + 2, format!("'{field}' is not a number")))?;
            *row.get_mut(n).ok_or_else(|| fail(k + 2, format!("more than {} fields", SERIES_COLUMNS.len())))? = v;
            n += 1;
        }
        if n != SERIES_COLUMNS.len() {
            return Err(fail(k + 2, format!("{n} fields, {} expected", SERIES_COLUMNS.len())));
        }
        s.push_row(&row).ok_or_else(|| fail(k + 2, format!("supervisor code {} is not a byte", row[14])))?;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn digest_separates_parts() {
        assert_ne!(digest(&[b"ab", b"c"]), digest(&[b"a", b"bc"]));
        assert_eq!(digest(&[b"x"]), digest(&[b"x"]));
    }

    #[test]
    fn bad_series_rows_are_errors_naming_the_line() {
        let p = Path::new("t.csv");
        let header = SERIES_COLUMNS.join(",");
        assert!(parse_series_csv(p, "").unwrap_err().to_string().contains("line 1: empty file"));
        assert!(parse_series_csv(p, "t\n").unwrap_err().to_string().contains("header"));
        let short = format!("{header}\n1,2,3\n");
        assert!(parse_series_csv(p, &short).unwrap_err().to_string().contains("line 2: 3 fields"));
        let nan_text = format!("{header}\n{}x\n", "1,".repeat(14));
        assert!(parse_series_csv(p, &nan_text).unwrap_err().to_string().contains("line 2: 'x' is not a number"));
        let long = format!("{header}\n{}1\n", "1,".repeat(15));
        assert!(parse_series_csv(p, &long).unwrap_err().to_string().contains("more than 15 fields"));
    }

    #[test]
    fn series_round_trips() {
        let mut s = Series::default();
        for i in 0..3 {
            let x = f64::from(i) * 0.1;
            for v in [
                &mut s.t,
                &mut s.tau_kf,
                &mut s.tau_hat,
                &mut s.activation_gpr,
                &mut s.activation_emg,
                &mut s.activation_true,
                &mut s.v_gpr,
                &mut s.v_emg,
                &mut s.v_true,
                &mut s.p,
                &mut s.force_ref,
                &mut s.force_measured,
                &mut s.power,
            ] {
                v.push(x + 1.0 / 3.0);
            }
            s.knee_flexion.push(0.5);
            s.supervisor.push(3);
        }
        let back = parse_series_csv(Path::new("t.csv"), &series_csv(&s)).unwrap();
        for (a, b) in back.t.iter().zip(&s.t) {
            assert!((a - b).abs() <= 1e-9 * b.abs());
        }
        assert_eq!(back.supervisor, s.supervisor);
        assert!((back.knee_flexion[0] - 0.5).abs() < 1e-9);
    }
}
