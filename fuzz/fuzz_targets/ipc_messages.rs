//! The IPC wire values (exo-ipc): a command request from any 16 bytes through the controller's
//! value checks, and a reply from any 32 bytes through the host's decoding. Every outcome is a
//! typed command, refusal or error; a refusal's text formats.
#![no_main]

use exo_ipc::{CommandLimits, CommandReply, CommandRequest};
use libfuzzer_sys::fuzz_target;

fn u32_at(d: &[u8], i: usize) -> u32 {
    d.get(i..i + 4).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes)
}

fn f64_at(d: &[u8], i: usize) -> f64 {
    d.get(i..i + 8).and_then(|b| b.try_into().ok()).map_or(0.0, |b| f64::from_bits(u64::from_le_bytes(b)))
}

fuzz_target!(|data: &[u8]| {
    let request = CommandRequest { kind: u32_at(data, 0), law: u32_at(data, 4), value: f64_at(data, 8) };
    if let Err(refusal) = request.validate(&CommandLimits::default()) {
        let _ = refusal.to_string();
    }
    let reply = CommandReply {
        status: u32_at(data, 16),
        reason: u32_at(data, 20),
        value: f64_at(data, 24),
        lower: f64_at(data, 32),
        upper: f64_at(data, 40),
    };
    if let Ok(exo_ipc::Reply::Refused(r)) = reply.decode() {
        let _ = r.to_string();
    }
});
