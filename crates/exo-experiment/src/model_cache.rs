//! The GPR models of an experiment's trials, read once per process. Reading a model (eqs 11-18
//! of the MFAC paper: the Cholesky factor of its 1000-point kernel matrix and the certified
//! tables are computed at load) takes tens of milliseconds, against about a hundred for a
//! sweep's trial; every trial of a sweep, and most of an experiment's, use the same model.
//!
//! A model is known by where its text comes from: the bundled text, or a file by its resolved
//! path, size, modification time and (on Unix) device and inode. A model written again is a new
//! file to this cache (exo writes a model to a temporary file and renames it, a new inode), so a
//! retrained model is read afresh. A model that fails to read is not remembered: each trial gets
//! the error.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::SystemTime;

use exo_runtime::{AnyModel, Config, ControllerError};

/// Distinct models kept: more than any experiment uses; a caller looping over many models
/// keeps the latest ones.
const CAPACITY: usize = 8;

/// Where a model's text came from.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Source {
    /// The bundled text, by address and length.
    Bundled(usize, usize),
    /// A file as it was when read.
    File { path: PathBuf, len: u64, modified: Option<SystemTime>, device: u64, inode: u64 },
}

static MODELS: Mutex<Vec<(Source, Arc<AnyModel>)>> = Mutex::new(Vec::new());

/// The model `config` names (the bundled `embedded` text when the configuration names the
/// default model path, as [`exo_runtime::load_gpr`] reads it), read at most once per process
/// while the file is unchanged.
pub(crate) fn cached_model(config: &Config, embedded: Option<&'static str>) -> Result<Arc<AnyModel>, ControllerError> {
    let path = &config.subject.gpr_model;
    let source = match embedded.filter(|_| path == exo_runtime::DEFAULT_GPR_MODEL_PATH) {
        Some(text) => Source::Bundled(text.as_ptr() as usize, text.len()),
        None => {
            let resolved = config.resolve(path);
            match std::fs::metadata(&resolved) {
                Ok(meta) => file_source(resolved, &meta),
                // The reader names what is wrong with it.
                Err(_) => return exo_runtime::load_gpr(config, embedded).map(Arc::new),
            }
        }
    };
    remembered(source, || exo_runtime::load_gpr(config, embedded))
}

/// The model remembered under `source`, or the one `read` gives, remembered unless its file
/// changed while it was read.
fn remembered(
    source: Source,
    read: impl FnOnce() -> Result<AnyModel, ControllerError>,
) -> Result<Arc<AnyModel>, ControllerError> {
    // Held while reading: workers that start together wait for one read instead of each
    // doing it.
    let mut models = MODELS.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((_, model)) = models.iter().find(|(s, _)| *s == source) {
        return Ok(Arc::clone(model));
    }
    let model = Arc::new(read()?);
    // A file that changed while it was read is used once, not remembered under either name.
    if let Source::File { path, .. } = &source
        && std::fs::metadata(path).ok().map(|meta| file_source(path.clone(), &meta)) != Some(source.clone())
    {
        return Ok(model);
    }
    if models.len() == CAPACITY {
        models.remove(0);
    }
    models.push((source, Arc::clone(&model)));
    Ok(model)
}

fn file_source(path: PathBuf, meta: &std::fs::Metadata) -> Source {
    #[cfg(unix)]
    let (device, inode) = {
        use std::os::unix::fs::MetadataExt;
        (meta.dev(), meta.ino())
    };
    #[cfg(not(unix))]
    let (device, inode) = (0, 0);
    Source::File { path, len: meta.len(), modified: meta.modified().ok(), device, inode }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn config_with_model(dir: &std::path::Path, model: &str) -> Config {
        let text = exo_runtime::DEFAULT_CONFIG.replace(exo_runtime::DEFAULT_GPR_MODEL_PATH, model);
        assert_ne!(text, exo_runtime::DEFAULT_CONFIG, "the default config names the default model path");
        Config::from_toml_str(&text, dir).unwrap()
    }

    /// A folder holding the bundled model as `m.gpr.json`, that file, and a config naming it.
    fn model_in_a_folder() -> (tempfile::TempDir, std::path::PathBuf, Config) {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.gpr.json");
        std::fs::write(&file, exo_runtime::DEFAULT_GPR_MODEL).unwrap();
        let config = config_with_model(dir.path(), "m.gpr.json");
        (dir, file, config)
    }

    /// Writes the model again as exo writes models: a new file renamed over the old, which a
    /// cache must read afresh.
    fn rewrite(file: &std::path::Path) {
        let tmp = file.with_extension("tmp");
        std::fs::write(&tmp, exo_runtime::DEFAULT_GPR_MODEL).unwrap();
        std::fs::rename(&tmp, file).unwrap();
    }

    #[test]
    fn a_file_is_read_once_until_it_is_written_again() {
        let (_dir, file, config) = model_in_a_folder();
        let first = cached_model(&config, None).unwrap();
        let again = cached_model(&config, None).unwrap();
        assert!(Arc::ptr_eq(&first, &again), "the unchanged file is not read again");
        rewrite(&file);
        let renewed = cached_model(&config, None).unwrap();
        assert!(!Arc::ptr_eq(&first, &renewed), "a rewritten file is read again");
        assert_eq!(first.kind(), renewed.kind());
    }

    #[test]
    fn a_bad_file_is_an_error_each_time_and_not_remembered() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.gpr.json");
        std::fs::write(&file, b"{\"format\": \"exo-gpr-model\"").unwrap();
        let config = config_with_model(dir.path(), "bad.gpr.json");
        let e = cached_model(&config, None).unwrap_err().to_string();
        assert!(e.contains("bad.gpr.json"), "{e}");
        assert_eq!(cached_model(&config, None).unwrap_err().to_string(), e);
        // Mended in place: now it reads.
        std::fs::write(&file, exo_runtime::DEFAULT_GPR_MODEL).unwrap();
        cached_model(&config, None).unwrap();
        // A missing file is the reader's error, naming the file.
        let missing = config_with_model(dir.path(), "missing.gpr.json");
        let e = cached_model(&missing, None).unwrap_err().to_string();
        assert!(e.contains("missing.gpr.json"), "{e}");
    }

    #[test]
    fn a_file_replaced_while_it_is_read_is_used_once_and_not_remembered() {
        let (_dir, file, config) = model_in_a_folder();
        let resolved = config.resolve(&config.subject.gpr_model);
        let before = file_source(resolved.clone(), &std::fs::metadata(&resolved).unwrap());
        let used = remembered(before.clone(), || {
            let model = exo_runtime::load_gpr(&config, None);
            // Retrained meanwhile.
            rewrite(&file);
            model
        })
        .unwrap();
        let models = MODELS.lock().unwrap_or_else(PoisonError::into_inner);
        assert!(models.iter().all(|(s, _)| *s != before), "the model of the replaced file is not remembered");
        drop(models);
        let next = cached_model(&config, None).unwrap();
        assert!(!Arc::ptr_eq(&used, &next), "the next trial reads the new file");
        assert!(Arc::ptr_eq(&next, &cached_model(&config, None).unwrap()), "and remembers it");
    }

    #[test]
    fn the_bundled_text_is_read_once() {
        let config = Config::bundled_default().unwrap();
        let a = cached_model(&config, Some(exo_runtime::DEFAULT_GPR_MODEL)).unwrap();
        let b = cached_model(&config, Some(exo_runtime::DEFAULT_GPR_MODEL)).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
    }
}
