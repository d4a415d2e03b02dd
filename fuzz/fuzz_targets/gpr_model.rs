//! GPR model file bytes -> `AnyModel` (exo-gpr), with small limits so a valid model is
//! factorised quickly: bounded sizes, checksum, declared sizes, the factorisation check.
#![no_main]

use exo_gpr::{AnyModel, LoadLimits};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = LoadLimits { max_points: 64, max_bytes: 1 << 20 };
    if let Ok(mut model) = AnyModel::from_json_bytes_with(data, &limits) {
        let m = model.as_model_mut();
        let x = vec![0.5; m.n_inputs()];
        let _ = m.estimate(&x);
    }
});
