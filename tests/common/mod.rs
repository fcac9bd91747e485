//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use cartlab::config::Profile;

/// SplitMix64: a tiny seeded generator so sampled tests are reproducible without a dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

pub fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

pub fn profile(name: &str) -> Profile {
    Profile::load(&repo_path("profiles").join(name)).expect("shipped profile loads")
}

/// What the Python helpers import: the independent MCAP reader (`mcap`, `jsonschema`, and
/// `mcap-protobuf-support` for the 3D scene's protobuf, decoded from the descriptors in the
/// file) and the Foxglove client (`websockets`). `.ci/run` installs the same list.
const PY_PACKAGES: [&str; 4] = ["mcap", "jsonschema", "websockets", "mcap-protobuf-support"];

/// A Python with [`PY_PACKAGES`]: `CARTLAB_PYTHON`, else `target/pyvenv` (created here, once,
/// under a file lock, if missing; a venv made before a package joined the list gets it).
/// Fails — never skips — without python3.
pub fn python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        if let Some(p) = std::env::var_os("CARTLAB_PYTHON") {
            return PathBuf::from(p);
        }
        let venv = repo_path("").join("target").join("pyvenv");
        let py = venv.join("bin").join("python");
        let ready = venv.join(".cartlab-ready");
        let packages = PY_PACKAGES.join(" ") + "\n";
        let is_ready = || py.exists() && std::fs::read_to_string(&ready).is_ok_and(|r| r == packages);
        if is_ready() {
            return py;
        }
        std::fs::create_dir_all(repo_path("").join("target")).unwrap();
        // Another test process may be building it: take a lock on a file beside it.
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(repo_path("").join("target").join("pyvenv.lock"))
            .unwrap();
        let _guard = FileLock::exclusive(&lock);
        if is_ready() {
            return py;
        }
        if !py.exists() {
            let _ = std::fs::remove_dir_all(&venv);
            let out = Command::new("python3").args(["-m", "venv"]).arg(&venv).output().unwrap_or_else(|e| {
                panic!("the Python test helpers need python3 (or CARTLAB_PYTHON); running python3 failed: {e}")
            });
            assert!(
                out.status.success(),
                "python3 -m venv {} failed: {}",
                venv.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let out = Command::new(&py)
            .args(["-m", "pip", "install", "-q"])
            .args(PY_PACKAGES)
            .output()
            .unwrap_or_else(|e| panic!("running {} -m pip failed: {e}", py.display()));
        assert!(
            out.status.success(),
            "pip install {} into {} failed:\n{}{}",
            PY_PACKAGES.join(" "),
            venv.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::write(&ready, packages).unwrap();
        py
    })
}

/// The official Foxglove client under node (`tests/support/node/foxglove_npm_client.mjs`): the
/// script, its `node_modules` installed from the lock file (`npm ci`, once, under a file lock)
/// when missing. Fails — never skips — without node and npm.
pub fn foxglove_npm_client() -> &'static Path {
    static SCRIPT: OnceLock<PathBuf> = OnceLock::new();
    SCRIPT.get_or_init(|| {
        let dir = repo_path("tests/support/node");
        let script = dir.join("foxglove_npm_client.mjs");
        let ready = || {
            dir.join("node_modules/@foxglove/ws-protocol/package.json").exists()
                && dir.join("node_modules/ws/package.json").exists()
        };
        if ready() {
            return script;
        }
        std::fs::create_dir_all(repo_path("target")).unwrap();
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(repo_path("target").join("node_modules.lock"))
            .unwrap();
        let _guard = FileLock::exclusive(&lock);
        if ready() {
            return script;
        }
        let out = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--silent"])
            .current_dir(&dir)
            .output()
            .unwrap_or_else(|e| panic!("the live view's npm client test needs node and npm; running npm failed: {e}"));
        assert!(
            out.status.success(),
            "npm ci in {} failed:\n{}{}",
            dir.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        script
    })
}

/// `flock(2)` on a file for the life of the guard.
struct FileLock(i32);

impl FileLock {
    fn exclusive(f: &std::fs::File) -> FileLock {
        use std::os::fd::AsRawFd;
        let fd = f.as_raw_fd();
        // SAFETY: fd is an open descriptor owned by `f`, which outlives the guard.
        let rc = unsafe { libc::flock(fd, libc::LOCK_EX) };
        assert_eq!(rc, 0, "flock: {}", std::io::Error::last_os_error());
        FileLock(fd)
    }
}

impl Drop for FileLock {
    fn drop(&mut self) {
        // SAFETY: as above.
        unsafe { libc::flock(self.0, libc::LOCK_UN) };
    }
}

/// The `cartlab` binary of this build.
pub fn cartlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cartlab"))
}

/// `cartlab run --sim --headless --lock-step ARGS --script SCRIPT --record OUT` on the real
/// binary (a recording for a benchmark), its stdout discarded; panics with its stderr unless
/// it exits 0.
pub fn record_run(args: &[&str], script: &Path, out: &Path) {
    let run = cartlab()
        .args(["run", "--sim", "--headless", "--lock-step"])
        .args(args)
        .arg("--script")
        .arg(script)
        .arg("--record")
        .arg(out)
        .stdout(std::process::Stdio::null())
        .output()
        .expect("run");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

/// A lock-step 1 kHz session of simulated `case` running `script` for `duration_s`, recorded
/// in-process to `NAME.mcap` in a scratch directory of this test process named after `tag`;
/// the recording's path.
pub fn record_lock_step(tag: &str, name: &str, case: usize, script: &str, duration_s: f64) -> PathBuf {
    use cartlab::engine::{LoopMode, Script};
    use cartlab::session::{SessionConfig, run_headless};
    let dir = std::env::temp_dir().join(format!("cartlab-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let path = dir.join(format!("{name}.mcap"));
    let _ = std::fs::remove_file(&path);
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new(name), script).expect("script"),
        record: Some(path.clone()),
        recorder_queue: (duration_s * 1000.0) as usize + 4096,
        ..SessionConfig::new(
            cartlab::rig::Rig::sim_case(case).expect("rig"),
            Profile::embedded_default().expect("profile"),
            1000.0,
        )
    };
    run_headless(&cfg, std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false))).expect("session");
    path
}

/// Runs `cmd` to its end, its stdout captured (stderr to /dev/null): the wall time \[s\], the
/// child's peak resident set \[MB\] (`wait4`'s `ru_maxrss`) and its stdout. Panics unless it
/// exits 0.
pub fn run_measured(cmd: &mut Command) -> (f64, f64, String) {
    use std::process::Stdio;
    let started = std::time::Instant::now();
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("spawn");
    let pid = child.id() as libc::pid_t;
    // The report is read while the child runs, so a long one never fills the pipe.
    let mut stdout = child.stdout.take().expect("stdout");
    let reader = std::thread::spawn(move || {
        let mut out = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut out);
        out
    });
    // SAFETY: plain structs for wait4 to fill; `pid` is our own child, waited for once here.
    let (status, usage) = unsafe {
        let mut status = 0;
        let mut usage: libc::rusage = std::mem::zeroed();
        let r = libc::wait4(pid, &mut status, 0, &mut usage);
        assert_eq!(r, pid, "wait4");
        (status, usage)
    };
    let wall = started.elapsed().as_secs_f64();
    assert!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "{cmd:?} failed: status {status}");
    // Reaped by wait4 already: this only tells std so (ECHILD, ignored).
    let _ = child.wait();
    (wall, usage.ru_maxrss as f64 / 1024.0, reader.join().expect("reader"))
}

/// The JSON a successful command printed; the whole output if it failed.
pub fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON output")
}

/// The bridge tests' shared pieces (`tests/bridge_link.rs`, `tests/c_bridge.rs`).
pub mod bridge {
    use cartlab::config::Profile;
    use cartlab::rig::Rig;

    /// The closed-loop comparisons are about control, not the watchdog (tested with the
    /// shipped 3 periods): on a shared 2-core CI machine a thread can be preempted for a few ms
    /// (the README's measurements), which would disarm the cart mid-run with 3 periods.
    pub const TOLERANT_WATCHDOG_PERIODS: u32 = 30;

    pub fn tolerant(mut rig: Rig) -> Rig {
        rig.watchdog_periods = TOLERANT_WATCHDOG_PERIODS;
        rig
    }

    pub const ARM_AT_0: &str = "[[step]]\nat = 0.0\narm = true\n";

    /// An operator who keeps the rig armed: an arm every 50 ms in `[from, to)` of console time
    /// (a no-op while armed), so that one host stall tripping the watchdog does not leave the
    /// rest of a test disarmed.
    pub fn keep_armed(from_s: f64, to_s: f64) -> String {
        let mut s = String::new();
        let mut t = from_s;
        while t < to_s {
            s += &format!("[[step]]\nat = {t:.3}\narm = true\n");
            t += 0.05;
        }
        s
    }

    /// The controller of the link tests: the robust profile with the continuous rows and poles
    /// 60/60 (these tests check the link, not the controller; see tests/bridge_link.rs).
    pub fn link_profile() -> Profile {
        Profile::load(&super::repo_path("tests/fixtures/continuous-poles-60.toml")).expect("fixture profile")
    }
}

/// Real-time tests judged against what the host delivers in the same run (issue 27): a shared
/// VM preempts threads for milliseconds when its neighbours are busy, and a loop that misses
/// samples then is the host's failure, not the code's. [`realtime::judged_against_host`] runs
/// an attempt beside a bare sleep loop measuring the host's wake-up lateness; an attempt that
/// fails while the host was late is run again (up to four times); one that fails while the
/// host was on time fails the test at once, and so does the last attempt, whatever the host.
#[allow(dead_code)]
pub mod realtime {
    use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};

    /// The host's wake-up lateness over an attempt: a 1 ms sleep's overshoot.
    #[derive(Debug, Clone, Copy)]
    pub struct Lateness {
        pub p99_us: f64,
        pub max_us: f64,
        pub wakeups: usize,
        /// The attempt saw an overrun of its own ([`host_was_late`]).
        pub overrun_seen: bool,
    }

    impl Lateness {
        /// Late enough to break a 1 kHz loop's figures: a p99 past half a period or a single
        /// stall of four periods, or an overrun the attempt itself saw.
        pub fn busy(&self) -> bool {
            self.p99_us > 500.0 || self.max_us > 4000.0 || self.overrun_seen
        }
    }

    /// A thread sleeping 1 ms at a time until stopped, recording how late each wake-up was.
    struct Probe {
        stop: Arc<AtomicBool>,
        thread: std::thread::JoinHandle<Vec<f64>>,
    }

    impl Probe {
        fn start() -> Probe {
            let stop = Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            let thread = std::thread::spawn(move || {
                let mut late = Vec::with_capacity(60_000);
                while !flag.load(Ordering::Relaxed) {
                    let t = Instant::now();
                    std::thread::sleep(Duration::from_millis(1));
                    late.push((t.elapsed().as_secs_f64() - 1e-3).max(0.0) * 1e6);
                }
                late
            });
            Probe { stop, thread }
        }

        fn finish(self) -> Lateness {
            self.stop.store(true, Ordering::Relaxed);
            let mut late = self.thread.join().unwrap_or_default();
            late.sort_by(f64::total_cmp);
            let at = |q: f64| late.get(((late.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
            Lateness {
                p99_us: at(0.99),
                max_us: late.last().copied().unwrap_or(0.0),
                wakeups: late.len(),
                overrun_seen: false,
            }
        }
    }

    /// Set by an attempt that saw an overrun of its own (a bridge's Samples spaced far from
    /// its period): its failure is the host's as much as a late probe's.
    static OVERRUN_SEEN: AtomicBool = AtomicBool::new(false);

    /// Says that the running attempt saw the host late in its own timing (`why`, printed): a
    /// failure after it is attempted again, like one while the probe was late.
    pub fn host_was_late(why: &str) {
        eprintln!("the host was late in this attempt: {why}");
        OVERRUN_SEEN.store(true, Ordering::Relaxed);
    }

    /// Runs `attempt` (a scenario and its assertions) until it passes, again only while the
    /// host was late during a failed attempt (see the module doc).
    pub fn judged_against_host<T>(label: &str, attempt: impl Fn() -> T) -> T {
        const ATTEMPTS: usize = 4;
        for n in 1..=ATTEMPTS {
            OVERRUN_SEEN.store(false, Ordering::Relaxed);
            let probe = Probe::start();
            let result = catch_unwind(AssertUnwindSafe(&attempt));
            let mut lateness = probe.finish();
            lateness.overrun_seen = OVERRUN_SEEN.load(Ordering::Relaxed);
            match result {
                Ok(v) => {
                    if n > 1 {
                        eprintln!("{label}: passed on attempt {n} (host lateness {lateness:?})");
                    }
                    return v;
                }
                Err(_) if lateness.busy() && n < ATTEMPTS => {
                    eprintln!("{label}: attempt {n} failed while the host was late ({lateness:?}): again");
                }
                Err(e) => {
                    eprintln!("{label}: attempt {n} failed; host lateness {lateness:?}");
                    resume_unwind(e)
                }
            }
        }
        unreachable!("the last attempt returns or panics")
    }
}
