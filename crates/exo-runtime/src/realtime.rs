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
    /// This many control ticks in a row that overran their period are a fault (the supervisor
    /// ramps to pretension), in [1, 1000]. Default 5.
    pub max_consecutive_overruns: u32,
}

impl Default for RealtimeSettings {
    fn default() -> Self {
        Self {
            sched_fifo: true,
            control_priority: 80,
            force_priority: 90,
            lock_memory: true,
            control_cpu: None,
            force_cpu: None,
            max_consecutive_overruns: 5,
        }
    }
}

impl RealtimeSettings {
    /// Whether SCHED_FIFO is asked for and can be used safely: only with the two loops pinned
    /// to two distinct CPUs (two SCHED_FIFO threads free to share one CPU can starve each
    /// other). With `why`, the reason it falls back to normal scheduling.
    pub fn fifo_allowed(&self) -> Result<bool, String> {
        if !self.sched_fifo {
            return Ok(false);
        }
        match (self.control_cpu, self.force_cpu) {
            (Some(c), Some(f)) if c != f => Ok(true),
            _ => Err("SCHED_FIFO needs the two loops on two distinct CPUs (realtime.control_cpu, realtime.force_cpu): \
                      running both with normal scheduling"
                .to_owned()),
        }
    }
}

/// Counts control ticks that overran in a row; a run of `max` is a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverrunWatch {
    max: u32,
    run: u32,
}

impl OverrunWatch {
    /// A watch that faults on `max` consecutive overruns (at least 1).
    pub fn new(max: u32) -> Self {
        Self { max: max.max(1), run: 0 }
    }

    /// Notes one tick (`overran`: it ended after its period, or periods were skipped before
    /// it); true when the run of overruns reaches the limit (and on every tick it lasts).
    pub fn note(&mut self, overran: bool) -> bool {
        self.run = if overran { self.run.saturating_add(1) } else { 0 };
        self.run >= self.max
    }
}

/// Set by SIGINT / SIGTERM; the executors turn it into an emergency stop on the next tick.
static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Async-signal-safe: one atomic store.
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// Installs the SIGINT and SIGTERM handlers (idempotent), and ignores SIGXFSZ: a log that
/// reaches the file-size limit must fail its write (which the session then acts on), not kill
/// the controller with the motor in whatever state it was.
pub fn install_signal_handlers() -> Result<(), String> {
    // SAFETY: setting a signal's disposition to SIG_IGN touches no memory of ours.
    if unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) } == libc::SIG_ERR {
        return Err(format!("signal(SIGXFSZ): {}", std::io::Error::last_os_error()));
    }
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

/// Free space of a file system and whether this process may write to a directory on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FreeSpace {
    /// Bytes available to this process.
    pub bytes: u64,
    /// Whether the directory is writable by this process.
    pub writable: bool,
}

/// [`FreeSpace`] of the directory `dir`.
pub fn free_space(dir: &std::path::Path) -> Result<FreeSpace, String> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).map_err(|_| "the path holds a NUL byte".to_owned())?;
    // SAFETY: `path` is a NUL-terminated string that outlives both calls; `stats` is a plain
    // struct the call fills in.
    let (rc, stats, writable) = unsafe {
        let mut stats: libc::statvfs = core::mem::zeroed();
        let rc = libc::statvfs(path.as_ptr(), &mut stats);
        (rc, stats, libc::access(path.as_ptr(), libc::W_OK) == 0)
    };
    if rc != 0 {
        return Err(format!("statvfs: {}", std::io::Error::last_os_error()));
    }
    // The field types differ between targets (u32 on 32-bit ARM): widen on every one.
    #[allow(clippy::useless_conversion)]
    let bytes = u64::from(stats.f_bavail).saturating_mul(u64::from(stats.f_frsize));
    Ok(FreeSpace { bytes, writable })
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
    match config.fifo_allowed() {
        Ok(true) => {
            if let Err(e) = set_fifo_priority(priority) {
                warnings.push(e);
            }
        }
        Ok(false) => {}
        Err(e) => warnings.push(e),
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
    #![allow(clippy::unwrap_used)]
    use super::{OverrunWatch, RealtimeSettings, next_period};

    #[test]
    fn a_run_of_control_overruns_is_a_fault() {
        let mut w = OverrunWatch::new(3);
        assert_eq!([true, true, false, true, true].map(|o| w.note(o)), [false; 5], "interrupted runs are not a fault");
        assert!(w.note(true), "the third in a row is");
        assert!(w.note(true), "and it lasts while the run does");
        assert!(!w.note(false));
    }

    #[test]
    fn sched_fifo_without_two_distinct_cpus_falls_back_with_a_reason() {
        let unpinned = RealtimeSettings::default();
        assert!(unpinned.fifo_allowed().unwrap_err().contains("two distinct CPUs"));
        let pinned = RealtimeSettings { control_cpu: Some(0), force_cpu: Some(1), ..RealtimeSettings::default() };
        assert_eq!(pinned.fifo_allowed(), Ok(true));
        let off = RealtimeSettings { sched_fifo: false, ..RealtimeSettings::default() };
        assert_eq!(off.fifo_allowed(), Ok(false));
    }

    #[test]
    fn a_late_period_runs_at_once_and_a_missed_one_is_skipped() {
        // Period 10, start 100: period 1 is due at 110.
        assert_eq!(next_period(0, 100, 10, 105), (1, 0), "on time");
        assert_eq!(next_period(0, 100, 10, 119), (1, 0), "late by less than a period: run it now");
        assert_eq!(next_period(0, 100, 10, 120), (3, 2), "periods 1 and 2 missed: next is 3, due at 130");
        assert_eq!(next_period(4, 100, 10, 171), (8, 3));
    }
}
