//! URDF text -> `LegModel` (exo-core): bounded pre-scan, urdf-rs, model validation. Any input
//! is Ok or a `ModelError`; never a panic, a stack overflow or an unbounded allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = exo_core::model::LegModel::from_urdf_str(text);
    }
});
