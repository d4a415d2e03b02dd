//! The device configuration a session starts from, for `exo-controller` and `exo sim run`
//! alike: the TOML file of `--config`, or the bundled default (the simulated S1, static squat,
//! MFAC) with the bundled GPR model embedded, so it runs from any directory. No equation of
//! the MFAC paper.

use std::path::Path;

use exo_runtime::{Config, ConfigError, DEFAULT_CONFIG, DEFAULT_GPR_MODEL};

/// A validated configuration with what a session needs beside it.
pub struct DeviceConfig {
    /// The configuration.
    pub config: Config,
    /// Its TOML text, stored in the session log.
    pub text: String,
    /// The bundled GPR model, when the configuration is the bundled default.
    pub embedded_model: Option<&'static str>,
}

/// Reads and validates `path` (relative paths in it resolve against its directory), or the
/// bundled default without one. `invalid` words the error of a file that is read but refused.
pub fn read(path: Option<&Path>, invalid: impl FnOnce(&Path, ConfigError) -> String) -> Result<DeviceConfig, String> {
    let Some(path) = path else {
        let config = Config::bundled_default().map_err(|e| e.to_string())?;
        return Ok(DeviceConfig { config, text: DEFAULT_CONFIG.to_owned(), embedded_model: Some(DEFAULT_GPR_MODEL) });
    };
    let (config, text) = Config::load_with_text(path).map_err(|e| match e {
        // These name the path already.
        ConfigError::Read { .. } | ConfigError::NotAConfigFile { .. } => e.to_string(),
        e => invalid(path, e),
    })?;
    Ok(DeviceConfig { config, text, embedded_model: None })
}
