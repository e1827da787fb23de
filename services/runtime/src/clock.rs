//! The wall clock of real-time mode: `CLOCK_MONOTONIC`, absolute-time sleeps
//! (`clock_nanosleep(TIMER_ABSTIME)`), timer slack and real-time scheduling.
//!
//! Ticks in real time are `monotonic_ns / period_ns`, so every process on the machine agrees on
//! the tick number of a period without exchanging anything.

/// `CLOCK_MONOTONIC` in nanoseconds.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64).wrapping_mul(1_000_000_000).wrapping_add(ts.tv_nsec as u64)
}

/// Sleep until `deadline_ns` on `CLOCK_MONOTONIC` (absolute; a signal ends the sleep early
/// so the caller sees its stop flag). Returns immediately if it has
/// passed.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
    // TIMER_ABSTIME. EINTR (a signal) simply returns early so the caller sees its stop flag.
    unsafe {
        libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut());
    }
}

/// Sleep for `ns` nanoseconds (relative).
pub fn sleep_ns(ns: u64) {
    sleep_until_ns(monotonic_ns().saturating_add(ns));
}

/// Set this thread's timer slack to 1 ns so absolute sleeps wake on time (the default slack of
/// 50 µs would eat half the latency budget).
pub fn set_min_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an unsigned long value and no pointers.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
}

/// Why real-time scheduling could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum SchedError {
    #[error("sched_setscheduler(SCHED_FIFO, {priority}) failed: {source} (needs CAP_SYS_NICE or an RLIMIT_RTPRIO)")]
    Fifo { priority: u32, source: std::io::Error },
    #[error("sched_setaffinity(cpu {cpu}) failed: {source}")]
    Affinity { cpu: u32, source: std::io::Error },
}

/// Apply SCHED_FIFO with `priority` (1–99; 0 leaves normal scheduling) and pin to `cpu`.
pub fn apply_scheduling(priority: u32, cpu: Option<u32>) -> Result<(), SchedError> {
    if let Some(cpu) = cpu {
        // SAFETY: cpu_set_t is plain data; CPU_SET indexes inside it for cpu < CPU_SETSIZE
        // (validated to ≤ 1023 by the deployment file).
        let rc = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut set);
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc != 0 {
            return Err(SchedError::Affinity { cpu, source: std::io::Error::last_os_error() });
        }
    }
    if priority > 0 {
        let param = libc::sched_param { sched_priority: priority as libc::c_int };
        // SAFETY: `param` is a valid sched_param.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc != 0 {
            return Err(SchedError::Fifo { priority, source: std::io::Error::last_os_error() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_increases_and_absolute_sleep_waits() {
        set_min_timer_slack();
        let a = monotonic_ns();
        sleep_until_ns(a + 2_000_000);
        let b = monotonic_ns();
        assert!(b >= a + 2_000_000, "slept {} ns", b - a);
        // a deadline in the past returns at once
        sleep_until_ns(a);
        assert!(monotonic_ns() - b < 1_000_000_000);
    }
}
