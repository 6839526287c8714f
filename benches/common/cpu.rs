//! Process CPU time, shared by the benches (each bench is its own crate; included by `#[path]`).

/// Process CPU time (s). On a shared machine wall time also counts the time other jobs hold the
/// core; CPU time does not (cache and memory contention still show), so it is the steadier of
/// the two when the load is high. All threads count, so it is only comparable at 1 thread.
/// NaN where the clock is unavailable.
pub fn cpu_s() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes into the timespec we own.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    f64::NAN
}
