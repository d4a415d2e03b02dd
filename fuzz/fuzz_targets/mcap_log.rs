//! MCAP bytes -> every log reader of exo-log (`check`, `info`, `recover`, `TickReader`, the CSV
//! export): each length from the file bounded before it is allocated. The readers take paths,
//! so each input is written to a file of its own first.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("exo-fuzz-mcap-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let input = dir.join("input.mcap");
    let _ = std::fs::remove_file(&input);
    if std::fs::write(&input, data).is_err() {
        return;
    }
    let _ = exo_log::check(&input);
    let _ = exo_log::info(&input);
    if let Ok(reader) = exo_log::TickReader::open(&input) {
        for tick in reader.take(100_000) {
            if tick.is_err() {
                break;
            }
        }
    }
    let recovered = dir.join("recovered.mcap");
    let _ = std::fs::remove_file(&recovered);
    if exo_log::recover(&input, &recovered).is_ok() {
        // What recover writes must itself be a valid log.
        assert!(exo_log::check(&recovered).is_ok(), "recover wrote a log that does not check");
    }
    let csv = dir.join("csv");
    let _ = std::fs::remove_dir_all(&csv);
    let _ = exo_log::export_csv(&input, Some(&csv), &[]);
});
