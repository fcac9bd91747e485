//! What the host operating system gives a session: real-time scheduling for the loop
//! thread, the process's CPU time, and the shutdown flag that signals raise. The only
//! `libc` calls of the loop's side live here.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// SCHED_FIFO for the calling thread where permitted; `false` (and nothing changed) where not.
pub fn try_realtime_priority() -> bool {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 50 };
        // SAFETY: plain syscall on the calling thread with a valid parameter struct.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// User + system CPU time of the process \[s\].
pub fn cpu_time_s() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_SELF, &mut u) != 0 {
            return 0.0;
        }
        let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
        t(u.ru_utime) + t(u.ru_stime)
    }
}

/// Ctrl-C, SIGTERM and a panic in any thread all raise one flag the loop polls each tick.
/// Installed once per process by whichever entry point runs a loop (a session, the bridge
/// emulator).
pub fn shutdown_flag() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let flag = stop.clone();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        flag.store(true, Ordering::SeqCst);
        previous(info);
    }));
    Ok(stop)
}
