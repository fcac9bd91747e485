//! Rig files (`rigs/*.toml`): how the console talks to a rig and converts its integers, and,
//! for a simulated rig, the true plant behind it. Documented in `rigs/README.md`; every error
//! names the file, the key and the reason.

pub mod convert;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::config::{Checker, ConfigError, parse_toml};
use crate::plant::{Disturbances, MAX_CARTS, PlantParams};
use convert::{Conversions, MAX_CHANNELS};

/// The six simulated cases of the paper's Fig. 7 (spec §7), embedded in the binary so
/// `--case N` works from any directory.
pub const SIM_CASES: [(&str, &str); 6] = [
    ("sim-case1.toml", include_str!("../../rigs/sim-case1.toml")),
    ("sim-case2.toml", include_str!("../../rigs/sim-case2.toml")),
    ("sim-case3.toml", include_str!("../../rigs/sim-case3.toml")),
    ("sim-case4.toml", include_str!("../../rigs/sim-case4.toml")),
    ("sim-case5.toml", include_str!("../../rigs/sim-case5.toml")),
    ("sim-case6.toml", include_str!("../../rigs/sim-case6.toml")),
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigToml {
    name: String,
    backend: String,
    encoder: EncoderToml,
    dac: DacToml,
    estimator: EstimatorToml,
    safety: SafetyToml,
    sim: Option<SimToml>,
    serial: Option<SerialToml>,
    udp: Option<UdpToml>,
    failsafe: Option<FailsafeToml>,
    live: Option<LiveToml>,
}

/// `[live]`: watching the rig's sessions from elsewhere (rigs/README.md, "`[live]`").
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LiveToml {
    foxglove: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FailsafeToml {
    #[serde(default = "default_true")]
    enabled: bool,
    brake_gain_n_s_per_m: Option<f64>,
    brake_force_n: Option<f64>,
    #[serde(default = "default_v_stop")]
    v_stop_m_per_s: f64,
    #[serde(default = "default_brake_max")]
    brake_max_s: f64,
    #[serde(default = "default_true")]
    required: bool,
}

fn default_true() -> bool {
    true
}
fn default_v_stop() -> f64 {
    0.005
}
fn default_brake_max() -> f64 {
    0.5
}

/// The braking a protocol 1.1 bridge applies after a trip (`[failsafe]` of a bridge rig; see
/// rigs/README.md, "Failsafe braking"), in SI. The bridge's own units are worked out when a
/// session starts, from the conversions, the bridge's rate and the profile's nominal mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeSpec {
    /// b \[N·s/m\]; `None`: 0.5·m̃/T, from the profile and the rate.
    pub brake_gain_n_s_per_m: Option<f64>,
    /// The largest braking force \[N\], ≤ the DAC's force limit.
    pub brake_force_n: f64,
    /// Braking ends below this speed \[m/s\].
    pub v_stop_m_per_s: f64,
    /// Braking ends this long after it began \[s\].
    pub brake_max_s: f64,
    /// Arming waits until the bridge has confirmed the failsafe since it (re)started
    /// (`[failsafe] required`, default true): a trip must not leave the armed cart to coast.
    pub required: bool,
}

/// The fastest bridge a rig may name \[Hz\] (the console's loop runs at most 20 kHz).
pub const MAX_SAMPLE_RATE_HZ: u32 = 20_000;

/// Most periods `safety.watchdog_periods` may be: beyond it a cart whose console died runs on
/// its last command for too long (1 s at 1 kHz).
pub const MAX_WATCHDOG_PERIODS: u32 = 1000;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SerialToml {
    /// Default port; `--port` overrides it.
    port: Option<PathBuf>,
    baud: u32,
    sample_rate_hz: u32,
    #[serde(default = "default_command_delay")]
    command_delay_ticks: u32,
}

/// A bridge writes the DAC at its next interrupt: the command of sample k acts from k + 1.
fn default_command_delay() -> u32 {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct UdpToml {
    bind: String,
    peer: String,
    sample_rate_hz: u32,
    #[serde(default = "default_command_delay")]
    command_delay_ticks: u32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EncoderToml {
    counts_per_m: Vec<f64>,
    sign: Option<Vec<i8>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DacToml {
    bits: u32,
    full_scale_v: f64,
    n_per_volt: f64,
    force_limit_n: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EstimatorToml {
    velocity_cutoff_hz: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SafetyToml {
    x_hard_m: f64,
    #[serde(default = "default_watchdog")]
    watchdog_periods: u32,
}

fn default_watchdog() -> u32 {
    3
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SimToml {
    plant: PlantParams,
    #[serde(default)]
    disturbances: Disturbances,
    #[serde(default)]
    compute_delay_ticks: u32,
    #[serde(default)]
    encoder_noise_counts_rms: f64,
    #[serde(default)]
    encoder_seed: u64,
}

/// Which backend a rig file describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendKind {
    /// `backend = "sim"`: the console runs the simulated plant of `[sim]` itself.
    Sim,
    /// `backend = "serial"`: a bridge on a serial line (`[serial]`).
    Serial,
    /// `backend = "udp"`: a bridge over UDP (`[udp]`).
    Udp,
}

/// The simulated plant behind a `backend = "sim"` rig.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSpec {
    /// The true plant (`[sim.plant]`): its carts, coupling springs, RK4 rate and hard stops.
    pub plant: PlantParams,
    /// What acts on the plant besides the motor: a shaken table, pushes (`[sim.disturbances]`).
    pub disturbances: Disturbances,
    /// 0: the command computed from a sample acts at once; 1: one tick later.
    pub compute_delay_ticks: u32,
    /// The simulated encoders' Gaussian noise \[counts RMS\]; 0 for an ideal quantising encoder.
    pub encoder_noise_counts_rms: f64,
    /// Seed of that noise (channel `ch` draws from `encoder_seed + ch`).
    pub encoder_seed: u64,
}

/// How the console reaches a bridge (`[serial]` or `[udp]` of a rig file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// A bridge on a serial line (`[serial]`).
    Serial {
        /// The device (or a symlink to it); `None` if only `--port` will say.
        port: Option<PathBuf>,
        /// Line speed \[baud\], checked to carry a Sample every period.
        baud: u32,
        /// The bridge's sampling rate, the loop's rate \[Hz\].
        sample_rate_hz: u32,
    },
    /// A bridge over UDP (`[udp]`).
    Udp {
        /// The console's own address and port.
        bind: SocketAddr,
        /// The bridge's address and port.
        peer: SocketAddr,
        /// The bridge's sampling rate, the loop's rate \[Hz\].
        sample_rate_hz: u32,
    },
}

impl LinkSpec {
    /// The bridge's sampling rate, which is the loop's rate.
    pub fn sample_rate_hz(&self) -> u32 {
        match self {
            Self::Serial { sample_rate_hz, .. } | Self::Udp { sample_rate_hz, .. } => *sample_rate_hz,
        }
    }
}

/// A validated rig.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Where it came from (a path, or `embedded:NAME`).
    pub source: PathBuf,
    /// The rig's name (`name`): in the backend's and the live view's names, and recorded with each session.
    pub name: String,
    /// What drives it: the simulator, a serial bridge or a UDP bridge.
    pub backend: BackendKind,
    /// The scales between the rig's integers and SI: encoder counts ↔ metres, force ↔ DAC codes.
    pub conv: Conversions,
    /// Cutoff `f_c` of the estimator's velocity low-pass \[Hz\] (`estimator.velocity_cutoff_hz`).
    pub velocity_cutoff_hz: f64,
    /// Software travel limit \[m\]: beyond it the safety layer zeroes and disarms.
    pub x_hard_m: f64,
    /// N: consecutive missing samples the console rides through; it trips when none has come
    /// for N + 1.5 periods (rigs/README.md, "Arming and the watchdogs").
    pub watchdog_periods: u32,
    /// Bridge rigs: the failsafe braking asked of the bridge (`None`: disabled, or a sim rig).
    pub failsafe: Option<FailsafeSpec>,
    /// Simulated rigs: the true plant behind the encoder and the DAC (`[sim]`).
    pub sim: Option<SimSpec>,
    /// The bridge link (serial and UDP rigs).
    pub link: Option<LinkSpec>,
    /// The file's text as read, for the recording.
    pub text: String,
    /// Bridge rigs: ticks between a sample and the instant its command acts
    /// (`serial.command_delay_ticks` / `udp.command_delay_ticks`, default 1).
    pub link_delay_ticks: u32,
    /// `live.foxglove`: every `cartlab run` of this rig serves its live view here.
    pub foxglove: Option<SocketAddr>,
}

impl Rig {
    /// Ticks between a sample and the instant its command acts (spec §9): the simulator's
    /// `[sim] compute_delay_ticks`, or the bridge's `command_delay_ticks`.
    pub fn command_delay_ticks(&self) -> u32 {
        match &self.sim {
            Some(sim) => sim.compute_delay_ticks,
            None => self.link_delay_ticks,
        }
    }

    /// Reads and validates a rig file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::config::read_config(path)?;
        Self::parse(path, &text)
    }

    /// One of the embedded simulated cases (1..=6).
    pub fn sim_case(case: usize) -> Result<Self, ConfigError> {
        let (name, text) = SIM_CASES.get(case.wrapping_sub(1)).ok_or_else(|| {
            ConfigError::invalid("--case", "case", format!("no simulated case {case}: the cases are 1 to 6"))
        })?;
        Self::parse(Path::new(&format!("embedded:{name}")), text)
    }

    /// Parses and validates rig text, one table at a time; `file` names it in errors.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let raw: RigToml = parse_toml(file, text)?;
        let chk = Checker::new(file);
        let backend = match raw.backend.as_str() {
            "sim" => BackendKind::Sim,
            "serial" => BackendKind::Serial,
            "udp" => BackendKind::Udp,
            other => {
                return Err(chk.err("backend", format!("unknown backend `{other}` (expected sim, serial or udp)")));
            }
        };
        let conv = conversions(&chk, &raw.encoder, &raw.dac)?;
        let velocity_cutoff_hz =
            chk.between("estimator.velocity_cutoff_hz", raw.estimator.velocity_cutoff_hz, 1e-2, 1e5, "Hz")?;
        let x_hard_m = chk.between("safety.x_hard_m", raw.safety.x_hard_m, 1e-4, 1.0, "m")?;
        if !(1..=MAX_WATCHDOG_PERIODS).contains(&raw.safety.watchdog_periods) {
            return Err(chk.err(
                "safety.watchdog_periods",
                format!("must be 1 to {MAX_WATCHDOG_PERIODS} periods, got {}", raw.safety.watchdog_periods),
            ));
        }
        let failsafe = failsafe_spec(&chk, backend, raw.failsafe, &conv)?;
        let sim = sim_spec(&chk, backend, raw.sim, conv.channels, x_hard_m)?;
        let (link, link_delay_ticks) = link_spec(&chk, backend, raw.serial, raw.udp, conv.channels)?;
        let foxglove = raw.live.and_then(|l| l.foxglove).map(|a| socket_addr(&chk, "live.foxglove", &a)).transpose()?;
        Ok(Rig {
            foxglove,
            text: text.to_string(),
            link_delay_ticks,
            source: file.to_path_buf(),
            name: raw.name,
            backend,
            conv,
            velocity_cutoff_hz,
            x_hard_m,
            watchdog_periods: raw.safety.watchdog_periods,
            failsafe,
            sim,
            link,
        })
    }
}

/// `[encoder]` and `[dac]`: the conversions between SI and the rig's integers. Plausibility
/// ranges (rigs/README.md): `counts_per_m = [1e-300]` made the encoder blind while the true
/// cart ran 10 m.
fn conversions(chk: &Checker, encoder: &EncoderToml, dac: &DacToml) -> Result<Conversions, ConfigError> {
    let channels = encoder.counts_per_m.len();
    if channels == 0 || channels > MAX_CHANNELS {
        return Err(chk.err("encoder.counts_per_m", format!("needs 1 to {MAX_CHANNELS} channels, got {channels}")));
    }
    let mut counts_per_m = [1.0; MAX_CHANNELS];
    for (i, &c) in encoder.counts_per_m.iter().enumerate() {
        counts_per_m[i] = chk.between("encoder.counts_per_m", c, 1e2, 1e9, "counts/m")?;
    }
    let mut sign = [1.0; MAX_CHANNELS];
    if let Some(signs) = &encoder.sign {
        if signs.len() != channels {
            return Err(
                chk.err("encoder.sign", format!("needs one sign per channel ({channels}), got {}", signs.len()))
            );
        }
        for (i, &s) in signs.iter().enumerate() {
            sign[i] = match s {
                1 => 1.0,
                -1 => -1.0,
                other => return Err(chk.err("encoder.sign", format!("must be 1 or -1, got {other}"))),
            };
        }
    }
    if !(2..=32).contains(&dac.bits) {
        return Err(chk.err("dac.bits", format!("must be 2 to 32, got {}", dac.bits)));
    }
    Ok(Conversions {
        channels,
        counts_per_m,
        sign,
        dac_bits: dac.bits,
        dac_full_scale_v: chk.between("dac.full_scale_v", dac.full_scale_v, 1e-3, 100.0, "V")?,
        n_per_volt: chk.between("dac.n_per_volt", dac.n_per_volt, 1e-3, 1e3, "N/V")?,
        force_limit_n: chk.between("dac.force_limit_n", dac.force_limit_n, 1e-3, 1e3, "N")?,
    })
}

/// `[failsafe]`: a bridge rig's braking (the defaults when the table is absent); an error on a
/// simulated rig, `None` when disabled.
fn failsafe_spec(
    chk: &Checker,
    backend: BackendKind,
    table: Option<FailsafeToml>,
    conv: &Conversions,
) -> Result<Option<FailsafeSpec>, ConfigError> {
    let f = match (backend, table) {
        (BackendKind::Sim, Some(_)) => {
            return Err(chk.err(
                "failsafe",
                "only a bridge rig (serial or udp) has a [failsafe] table: the simulator is not a bridge".into(),
            ));
        }
        (BackendKind::Sim, None) => return Ok(None),
        (_, Some(f)) if !f.enabled => return Ok(None),
        (_, f) => f.unwrap_or(FailsafeToml {
            enabled: true,
            brake_gain_n_s_per_m: None,
            brake_force_n: None,
            v_stop_m_per_s: default_v_stop(),
            brake_max_s: default_brake_max(),
            required: true,
        }),
    };
    let brake_gain_n_s_per_m =
        f.brake_gain_n_s_per_m.map(|b| chk.positive("failsafe.brake_gain_n_s_per_m", b)).transpose()?;
    let brake_force_n = chk.positive("failsafe.brake_force_n", f.brake_force_n.unwrap_or(conv.force_limit_n))?;
    if brake_force_n > conv.force_limit_n {
        return Err(chk.err(
            "failsafe.brake_force_n",
            format!("must not exceed dac.force_limit_n = {} N, got {brake_force_n}", conv.force_limit_n),
        ));
    }
    let brake_max_s = f.brake_max_s;
    if !(brake_max_s.is_finite() && (0.001..=60.0).contains(&brake_max_s)) {
        return Err(chk.err("failsafe.brake_max_s", format!("must be 0.001 to 60 s, got {brake_max_s}")));
    }
    Ok(Some(FailsafeSpec {
        brake_gain_n_s_per_m,
        brake_force_n,
        v_stop_m_per_s: chk.positive("failsafe.v_stop_m_per_s", f.v_stop_m_per_s)?,
        brake_max_s,
        required: f.required,
    }))
}

/// `[sim]`: the true plant of a simulated rig (required there, an error elsewhere), one
/// encoder channel per cart, its hard stops beyond the software travel limit.
fn sim_spec(
    chk: &Checker,
    backend: BackendKind,
    table: Option<SimToml>,
    channels: usize,
    x_hard_m: f64,
) -> Result<Option<SimSpec>, ConfigError> {
    let s = match (backend, table) {
        (BackendKind::Sim, Some(s)) => s,
        (BackendKind::Sim, None) => {
            return Err(chk.err("sim", "missing: a backend = \"sim\" rig needs a [sim] table".into()));
        }
        (_, Some(_)) => return Err(chk.err("sim", "only a backend = \"sim\" rig has a [sim] table".into())),
        (_, None) => return Ok(None),
    };
    let carts = s.plant.carts.len();
    s.plant.validate().map_err(|e| chk.err("sim.plant", e.to_string()))?;
    s.disturbances.validate(carts).map_err(|e| chk.err("sim.disturbances", e.to_string()))?;
    if carts > MAX_CARTS || carts != channels {
        return Err(chk.err(
            "encoder.counts_per_m",
            format!("a simulated rig needs one encoder channel per cart ({carts}), got {channels}"),
        ));
    }
    if s.plant.end_stop_m <= x_hard_m {
        return Err(chk.err(
            "sim.plant.end_stop_m",
            format!(
                "the hard stops must lie beyond the software travel limit safety.x_hard_m = {x_hard_m}, got {}",
                s.plant.end_stop_m
            ),
        ));
    }
    if s.compute_delay_ticks > 1 {
        return Err(chk.err("sim.compute_delay_ticks", format!("must be 0 or 1, got {}", s.compute_delay_ticks)));
    }
    if !(s.encoder_noise_counts_rms.is_finite() && s.encoder_noise_counts_rms >= 0.0) {
        return Err(chk.err(
            "sim.encoder_noise_counts_rms",
            format!("must be a finite number ≥ 0, got {}", s.encoder_noise_counts_rms),
        ));
    }
    Ok(Some(SimSpec {
        plant: s.plant,
        disturbances: s.disturbances,
        compute_delay_ticks: s.compute_delay_ticks,
        encoder_noise_counts_rms: s.encoder_noise_counts_rms,
        encoder_seed: s.encoder_seed,
    }))
}

fn socket_addr(chk: &Checker, key: &str, a: &str) -> Result<SocketAddr, ConfigError> {
    a.parse::<SocketAddr>()
        .map_err(|e| chk.err(key, format!("`{a}` is not an IP address with a port (e.g. 192.168.1.20:50000): {e}")))
}

/// `[serial]` or `[udp]`: the link to a bridge (the one the backend names, and only it) and
/// the ticks until its command acts.
fn link_spec(
    chk: &Checker,
    backend: BackendKind,
    serial: Option<SerialToml>,
    udp: Option<UdpToml>,
    channels: usize,
) -> Result<(Option<LinkSpec>, u32), ConfigError> {
    let rate = |key: &str, hz: u32| {
        if (1..=MAX_SAMPLE_RATE_HZ).contains(&hz) {
            Ok(hz)
        } else {
            Err(chk.err(key, format!("must be 1 to {MAX_SAMPLE_RATE_HZ} Hz (the console's fastest loop), got {hz}")))
        }
    };
    let delay = |key: &str, d: u32| {
        if d as usize <= crate::control::MAX_DELAY_TICKS {
            Ok(d)
        } else {
            Err(chk.err(key, format!("must be 0 to {} ticks, got {d}", crate::control::MAX_DELAY_TICKS)))
        }
    };
    let link_delay_ticks = match (&serial, &udp) {
        (Some(s), _) => delay("serial.command_delay_ticks", s.command_delay_ticks)?,
        (_, Some(u)) => delay("udp.command_delay_ticks", u.command_delay_ticks)?,
        _ => 0,
    };
    let link = match (backend, serial, udp) {
        (BackendKind::Serial, Some(s), None) => {
            if !(1_200..=12_000_000).contains(&s.baud) {
                return Err(chk.err("serial.baud", format!("must be 1200 to 12000000, got {}", s.baud)));
            }
            // rigs/README.md, "Carriage": a Sample every period at 8N1 (10 bit times a byte),
            // within 80 % of the line for the Pongs, Hellos and Errors beside it. A Sample's
            // frame: 16 + 4·N payload bytes + 6 of framing (rigs/README.md).
            let frame = 16 + 4 * channels + 6;
            let need = (u64::from(s.sample_rate_hz) * 10 * frame as u64 * 5).div_ceil(4);
            if u64::from(s.baud) < need {
                return Err(chk.err(
                    "serial.baud",
                    format!(
                        "{} baud cannot carry {}-byte Samples at {} Hz: needs at least {need} (rigs/README.md, \"Carriage\")",
                        s.baud, frame, s.sample_rate_hz
                    ),
                ));
            }
            Some(LinkSpec::Serial {
                port: s.port,
                baud: s.baud,
                sample_rate_hz: rate("serial.sample_rate_hz", s.sample_rate_hz)?,
            })
        }
        (BackendKind::Udp, None, Some(u)) => Some(LinkSpec::Udp {
            bind: socket_addr(chk, "udp.bind", &u.bind)?,
            peer: socket_addr(chk, "udp.peer", &u.peer)?,
            sample_rate_hz: rate("udp.sample_rate_hz", u.sample_rate_hz)?,
        }),
        (BackendKind::Serial, None, _) => {
            return Err(chk.err("serial", "missing: a backend = \"serial\" rig needs a [serial] table".into()));
        }
        (BackendKind::Udp, _, None) => {
            return Err(chk.err("udp", "missing: a backend = \"udp\" rig needs a [udp] table".into()));
        }
        (_, Some(_), _) => {
            return Err(chk.err("serial", "only a backend = \"serial\" rig has a [serial] table".into()));
        }
        (_, _, Some(_)) => return Err(chk.err("udp", "only a backend = \"udp\" rig has a [udp] table".into())),
        (BackendKind::Sim, None, None) => None,
    };
    Ok((link, link_delay_ticks))
}
