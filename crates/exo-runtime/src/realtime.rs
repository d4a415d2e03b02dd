//! Operating-system services of the real-time executor, through libc: SCHED_FIFO priority,
//! locked memory, CPU affinity, absolute-deadline sleeps on `CLOCK_MONOTONIC`, and the
//! SIGINT/SIGTERM handler that raises the emergency-stop flag. Each is the one place in the
//! crate that needs `unsafe`; each call's safety argument is next to it. No equation.

#![allow(unsafe_code)]

use core::sync::atomic::{AtomicBool, Ordering};

/// `[realtime]`: how the two loops' threads are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSettings {
    /// Ask for SCHED_FIFO. Default true.
    pub sched_fifo: bool,
    /// SCHED_FIFO priority of the control thread, 1-99. Default 80.
    pub control_priority: u32,
    /// SCHED_FIFO priority of the force thread, 1-99. Default 90.
    pub force_priority: u32,
    /// mlockall(MCL_CURRENT | MCL_FUTURE). Default true.
    pub lock_memory: bool,
    /// CPU of the control thread; absent: any. Default none.
    pub control_cpu: Option<u32>,
    /// CPU of the force thread; absent: any. Default none.
    pub force_cpu: Option<u32>,
}

impl Default for RealtimeSettings {
    fn default() -> Self {
        Self { sched_fifo: true, control_priority: 80, force_priority: 90, lock_memory: true, control_cpu: None, force_cpu: None }
    }
}

/// Set by SIGINT / SIGTERM; the executors turn it into an emergency stop on the next tick.
static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Async-signal-safe: one atomic store.
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// Installs the SIGINT and SIGTERM handlers (idempotent).
pub fn install_signal_handlers() -> Result<(), String> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `sigaction` with a zeroed struct, an empty mask and a handler that only does
        // an atomic store (async-signal-safe); the struct outlives the call.
        let rc = unsafe {
            let mut action: libc::sigaction = core::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = libc::SA_RESTART;
            libc::sigaction(sig, &action, core::ptr::null_mut())
        };
        if rc != 0 {
            return Err(format!("sigaction({sig}): {}", std::io::Error::last_os_error()));
        }
    }
    Ok(())
}

/// Whether SIGINT or SIGTERM arrived.
pub fn signalled() -> bool {
    SIGNALLED.load(Ordering::SeqCst)
}

/// Locks the process's memory (current and future pages), so a page fault never stalls a loop.
pub fn lock_memory() -> Result<(), String> {
    // SAFETY: plain system call with flag arguments.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 { Ok(()) } else { Err(format!("mlockall: {} (raise `ulimit -l` / LimitMEMLOCK)", std::io::Error::last_os_error())) }
}

/// Makes the calling thread SCHED_FIFO at `priority` (1-99).
pub fn set_fifo_priority(priority: u32) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: priority as libc::c_int };
    // SAFETY: `pthread_self` is always valid for the calling thread; `param` outlives the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {priority}: {} (needs CAP_SYS_NICE or an rtprio limit, see docs/deploy.md)",
            std::io::Error::from_raw_os_error(rc)
        ))
    }
}

/// Pins the calling thread to `cpu`.
pub fn set_affinity(cpu: u32) -> Result<(), String> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it; the set outlives
    // the call and its size is passed.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu as usize, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 { Ok(()) } else { Err(format!("CPU affinity {cpu}: {}", std::io::Error::last_os_error())) }
}

/// `CLOCK_MONOTONIC` now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer for the call.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (absolute: no drift accumulates).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec { tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t, tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long };
    loop {
        // SAFETY: `ts` is valid; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut()) };
        if rc != libc::EINTR {
            break;
        }
    }
}

/// The period to run after period `k` of a loop whose period `j` is due at
/// `start_ns + j * period_ns`, when it finishes at `now_ns`: `k + 1` while that deadline is less
/// than a whole period behind, else the first deadline still ahead, so a stalled loop skips the
/// periods it missed instead of running them back to back on the same readings. Returns the
/// period and how many were skipped (counted as overruns).
pub fn next_period(k: u64, start_ns: u64, period_ns: u64, now_ns: u64) -> (u64, u64) {
    let next = k + 1;
    let due = start_ns.saturating_add(next.saturating_mul(period_ns));
    if now_ns < due.saturating_add(period_ns) {
        return (next, 0);
    }
    let ahead = (now_ns - start_ns) / period_ns + 1;
    (ahead, ahead - next)
}

/// Applies the `[realtime]` settings to the calling thread (memory lock once per process);
/// returns the warnings for what was not permitted (the loop then runs with normal scheduling).
pub fn apply(config: &RealtimeSettings, priority: u32, cpu: Option<u32>, lock: bool) -> Vec<String> {
    let mut warnings = Vec::new();
    if lock
        && config.lock_memory
        && let Err(e) = lock_memory()
    {
        warnings.push(e);
    }
    if config.sched_fifo
        && let Err(e) = set_fifo_priority(priority)
    {
        warnings.push(e);
    }
    if let Some(cpu) = cpu
        && let Err(e) = set_affinity(cpu)
    {
        warnings.push(e);
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::next_period;

    #[test]
    fn a_late_period_runs_at_once_and_a_missed_one_is_skipped() {
        // Period 10, start 100: period 1 is due at 110.
        assert_eq!(next_period(0, 100, 10, 105), (1, 0), "on time");
        assert_eq!(next_period(0, 100, 10, 119), (1, 0), "late by less than a period: run it now");
        assert_eq!(next_period(0, 100, 10, 120), (3, 2), "periods 1 and 2 missed: next is 3, due at 130");
        assert_eq!(next_period(4, 100, 10, 171), (8, 3));
    }
}
