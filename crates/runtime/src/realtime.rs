//! Real-time scheduling for the control loops of a deployment.
//!
//! The bridge's watchdog damps the robot after 3 control periods without a
//! command (12 ms for the model controller), so the controller and the
//! bridge must not wait behind a recorder compressing its log or a compiler:
//! on Linux they ask for `SCHED_FIFO`. Every thread the process creates
//! afterwards (the DDS and transport threads) inherits it, so call it first.

/// Puts the calling thread, and the threads it creates afterwards, on
/// `SCHED_FIFO` at `priority` (1..=99). Needs root, `CAP_SYS_NICE` or an
/// `rtprio` limit (`ulimit -r`); the error says which was missing.
pub fn raise_to_realtime(priority: i32) -> std::io::Result<()> {
    if !(1..=99).contains(&priority) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("real-time priority must be in 1..=99, got {priority}"),
        ));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid, initialised sched_param that lives for the
    // call; pid 0 names the calling thread; the call only reads it.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// [`raise_to_realtime`], or a warning on stderr naming `role` when the
/// system refuses (the run goes on at normal priority).
pub fn try_realtime(role: &str, priority: Option<i32>) {
    let Some(priority) = priority else {
        return;
    };
    if let Err(e) = raise_to_realtime(priority) {
        eprintln!(
            "warning: {role}: no real-time priority ({e}); running at normal priority, where \
             a busy machine can delay control ticks (run as root, or grant CAP_SYS_NICE / an \
             rtprio limit)"
        );
    }
}
