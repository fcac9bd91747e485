//! What the host operating system gives a session: real-time scheduling for the loop
//! thread, the process's CPU time, and the shutdown flag that signals raise. The only
//! `libc` calls of the loop's side live here.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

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

/// A closed pipe ends the process quietly, as for any Unix filter (`cartlab info … | head`),
/// instead of a write error — which `println!` turns into a panic. Called first by the
/// binary; an entry point that runs a loop then installs [`shutdown_flag`], which takes
/// SIGPIPE back for the orderly shutdown.
pub fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: resetting one signal's disposition to the default, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The signals that end a session the one orderly way (zero command, summary, finished
/// recording, terminal restored): Ctrl-C, a service manager's TERM, a terminal or ssh
/// session that went away (HUP), Ctrl-\ (QUIT), the user signals, and a pipe whose reader
/// left (PIPE, which would otherwise kill the process mid-write).
pub const SHUTDOWN_SIGNALS: [i32; 7] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGQUIT,
    signal_hook::consts::SIGUSR1,
    signal_hook::consts::SIGUSR2,
    signal_hook::consts::SIGPIPE,
];

/// Every signal of [`SHUTDOWN_SIGNALS`] and a panic in any thread raise one flag the loop
/// polls each tick. Installed once per process by whichever entry point runs a loop (a
/// session, the bridge emulator).
pub fn shutdown_flag() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in SHUTDOWN_SIGNALS {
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

/// Set by a shutdown signal once [`catch_interrupts`] is installed.
static INTERRUPTED: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// For a command that writes output files (`crate::output`) or runs experiments: INT, TERM,
/// HUP and QUIT stop killing the process and mark it [`interrupted`] instead, so a write
/// under way is discarded, not left half done, and an experiment's session stops the orderly
/// way (zero command, recording finished); a second signal of the same kind kills it as
/// before (an operator is never stuck). SIGPIPE keeps its default (a closed pipe on stdout
/// ends quietly). Installing it twice installs it once.
pub fn catch_interrupts() -> std::io::Result<()> {
    let mut result = Ok(());
    INTERRUPTED.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
            signal_hook::consts::SIGQUIT,
        ] {
            // The default action first: it runs only when the flag was already set (a second
            // signal), so the first one only sets it.
            if let Err(e) = signal_hook::flag::register_conditional_default(sig, flag.clone())
                .and_then(|_| signal_hook::flag::register(sig, flag.clone()))
            {
                result = Err(e);
            }
        }
        flag
    });
    result
}

/// Whether a shutdown signal arrived since [`catch_interrupts`].
pub fn interrupted() -> bool {
    INTERRUPTED.get().is_some_and(|f| f.load(Ordering::SeqCst))
}

/// The flag [`catch_interrupts`] raises, to stop a session with (`None` before it).
pub fn interrupt_flag() -> Option<Arc<AtomicBool>> {
    INTERRUPTED.get().cloned()
}

/// What the terminal on standard input did within a wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TerminalWait {
    /// Input is waiting to be read.
    Input,
    /// Nothing came.
    Quiet,
    /// The terminal is gone (hung up, closed): nothing will come, writes will fail.
    Gone,
}

/// Waits up to `timeout` for input on standard input. The console asks this before letting
/// its terminal library read, because that library, on a terminal that hung up, sees input
/// for ever and never returns.
pub fn wait_for_terminal(timeout: std::time::Duration) -> TerminalWait {
    let mut pfd = libc::pollfd { fd: 0, events: libc::POLLIN, revents: 0 };
    let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one valid pollfd we own.
    let n = unsafe { libc::poll(&mut pfd, 1, ms) };
    if n < 0 {
        // Interrupted by a signal (the console's SIGHUP among them): let the caller look at
        // its stop flag.
        return TerminalWait::Quiet;
    }
    if pfd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        TerminalWait::Gone
    } else if pfd.revents & libc::POLLIN != 0 {
        TerminalWait::Input
    } else {
        TerminalWait::Quiet
    }
}

/// Whether standard input and output are both a terminal (the console needs one to draw on
/// and to read keys from).
pub fn on_a_terminal() -> bool {
    // SAFETY: isatty on the process's own standard descriptors.
    unsafe { libc::isatty(0) == 1 && libc::isatty(1) == 1 }
}

/// The host's local date and time now, as a file name can hold it (`2026-12-21T18-26-52`:
/// no colons), from the C library's view of the time zone; UTC where it has none.
pub fn local_time_for_file_names() -> String {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let t = libc::time_t::try_from(now).unwrap_or(0);
    // SAFETY: a zeroed `tm` is a valid value of the plain C struct (integers and a null
    // zone pointer).
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    // SAFETY: localtime_r reads `t` and writes only into `tm`, both on this stack frame, and
    // keeps neither.
    let ok = unsafe { !libc::localtime_r(&t, &mut tm).is_null() };
    if !ok {
        return format!("t{now}");
    }
    format!(
        "{:04}-{:02}-{:02}T{:02}-{:02}-{:02}",
        tm.tm_year + 1900,
        tm.tm_mon + 1,
        tm.tm_mday,
        tm.tm_hour,
        tm.tm_min,
        tm.tm_sec
    )
}
