//! Device configuration TOML -> `Config` (exo-runtime): serde, typed settings, validation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = exo_runtime::Config::from_toml_str(text, std::path::Path::new("."));
    }
});
