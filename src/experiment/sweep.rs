//! `cartlab sweep`: Monte-Carlo over true plants — the cart analogue of the paper's Fig. 2
//! (biped: robust 97 % vs nominal 2 % success). Both controllers run on the same draws;
//! success means the true x1 never passed x_max by more than one count.
//!
//! Draws (documented in the README): cart-1 load uniform 0–2 kg; with probability ½ a second
//! cart (0.6 kg, load 0–2 kg) on a spring of 200–800 N/m; table shaking with amplitude
//! 0–3 m/s² at 1–6 Hz plus 0.2 m/s² RMS noise; random pushes of up to ±5 N, 0.2 s long,
//! every 2 s on average, on the outermost cart. Run `i` of seed `S` depends only on `(S, i)`,
//! so results are identical whatever the thread count.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use super::closed_loop::{RunError, run};
use super::fig7::profiles;
use crate::config::ConfigError;
use crate::plant::rng::Rng;
use crate::plant::{CartParams, RandomPushes, Sine, TableShake};
use crate::rig::Rig;

/// One drawn plant.
#[derive(Debug, Clone, Serialize)]
pub struct Draw {
    /// Run number `i` within the seed's sweep (with the seed, all the draw depends on).
    pub index: usize,
    /// Load added to cart 1 \[kg\].
    pub load1_kg: f64,
    /// The second cart, when drawn: its load \[kg\] and the coupling spring's stiffness \[N/m\].
    pub cart2: Option<(f64, f64)>,
    /// Amplitude of the table's sinusoidal shaking \[m/s²\].
    pub shake_m_s2: f64,
    /// Frequency of the table's shaking \[Hz\].
    pub shake_hz: f64,
    /// Largest magnitude of the random pushes on the outermost cart \[N\].
    pub push_max_n: f64,
}

/// One draw run under both controllers.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// The plant both controllers ran on.
    pub draw: Draw,
    /// Largest true x1 under the nominal CBF-CLF-QP while armed \[m\].
    pub nominal_max_x1_m: f64,
    /// The nominal CBF-CLF-QP never let the true x1 pass x_max by more than one count.
    pub nominal_safe: bool,
    /// Largest true x1 under the robust CBF-CLF-QP while armed \[m\].
    pub robust_max_x1_m: f64,
    /// The robust CBF-CLF-QP never let the true x1 pass x_max by more than one count.
    pub robust_safe: bool,
}

/// What `cartlab sweep` found: the two controllers' success rates over the draws.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// Draws run (each under both controllers).
    pub runs: usize,
    /// The seed the draws derive from.
    pub seed: u64,
    /// Length of every run \[s\].
    pub duration_s: f64,
    /// Fraction of the draws on which the nominal CBF-CLF-QP stayed safe (0 to 1).
    pub nominal_success: f64,
    /// Fraction of the draws on which the robust CBF-CLF-QP stayed safe (0 to 1).
    pub robust_success: f64,
    /// Largest true x1 over every draw under the robust controller \[m\] (`f64::MIN` with no draws).
    pub robust_worst_max_x1_m: f64,
    /// Every draw's run, in draw order.
    pub results: Vec<SweepRun>,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A shipped profile or the case-1 rig did not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// One of the closed-loop runs failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// The plant of run `index` for `seed`.
pub fn draw_rig(seed: u64, index: usize) -> Result<(Draw, Rig), ConfigError> {
    let mut rng = Rng::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut rig = Rig::sim_case(1)?;
    let sim = rig.sim.as_mut().ok_or_else(|| ConfigError::invalid("embedded:sim-case1.toml", "sim", "missing"))?;
    let load1 = 2.0 * rng.next_f64();
    sim.plant.carts[0].load_kg = load1;
    let mut cart2 = None;
    if rng.next_f64() < 0.5 {
        let load2 = 2.0 * rng.next_f64();
        let spring = 200.0 + 600.0 * rng.next_f64();
        sim.plant.carts.push(CartParams { load_kg: load2, mass_kg: 0.6, ..sim.plant.carts[0].clone() });
        sim.plant.coupling_n_per_m = vec![spring];
        rig.conv.channels = 2;
        rig.conv.counts_per_m[1] = rig.conv.counts_per_m[0];
        cart2 = Some((load2, spring));
    }
    let shake = 3.0 * rng.next_f64();
    let hz = 1.0 + 5.0 * rng.next_f64();
    let phase = std::f64::consts::TAU * rng.next_f64();
    sim.disturbances.table = Some(TableShake {
        sines: vec![Sine { amplitude_m_s2: shake, freq_hz: hz, phase_rad: phase }],
        noise_rms_m_s2: 0.2,
        noise_bandwidth_hz: 20.0,
        noise_highpass_hz: 0.0,
        seed: rng.next_u64(),
    });
    let push = 5.0 * rng.next_f64();
    sim.disturbances.random_pushes = Some(RandomPushes {
        cart: sim.plant.carts.len() - 1,
        mean_interval_s: 2.0,
        max_force_n: push,
        duration_s: 0.2,
        seed: rng.next_u64(),
    });
    sim.encoder_seed = rng.next_u64();
    rig.name = format!("sweep draw {index}");
    Ok((Draw { index, load1_kg: load1, cart2, shake_m_s2: shake, shake_hz: hz, push_max_n: push }, rig))
}

/// Runs `runs` draws of both controllers in parallel on the current rayon pool.
pub fn run_sweep(runs: usize, seed: u64, duration_s: f64, progress: bool) -> Result<SweepReport, SweepError> {
    let [nominal, robust] = profiles()?;
    let done = AtomicUsize::new(0);
    let show = progress && std::io::stderr().is_terminal();
    let results = (0..runs)
        .into_par_iter()
        .map(|i| {
            let (draw, rig) = draw_rig(seed, i)?;
            let n = run(&rig, &nominal, nominal.loop_rate_hz, duration_s, None, |_| {})?;
            let r = run(&rig, &robust, robust.loop_rate_hz, duration_s, None, |_| {})?;
            let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
            if show {
                eprint!("\rsweep: {finished}/{runs} runs");
            }
            Ok(SweepRun {
                draw,
                nominal_max_x1_m: n.max_x1_m,
                nominal_safe: !n.violated,
                robust_max_x1_m: r.max_x1_m,
                robust_safe: !r.violated,
            })
        })
        .collect::<Result<Vec<_>, SweepError>>()?;
    if show {
        eprintln!();
    }
    let rate = |f: fn(&SweepRun) -> bool| results.iter().filter(|r| f(r)).count() as f64 / runs.max(1) as f64;
    Ok(SweepReport {
        runs,
        seed,
        duration_s,
        nominal_success: rate(|r| r.nominal_safe),
        robust_success: rate(|r| r.robust_safe),
        robust_worst_max_x1_m: results.iter().map(|r| r.robust_max_x1_m).fold(f64::MIN, f64::max),
        results,
    })
}

impl SweepReport {
    /// Three lines of text: the draws and seed, then each controller's success rate \[%\] and
    /// the robust controller's worst peak x1 \[cm\].
    pub fn summary(&self) -> String {
        format!(
            "{} draws (seed {}, {} s each)\n  cbf-clf-qp          success {:>5.1} %\n  robust-cbf-clf-qp   success {:>5.1} %   (worst max x1 {:.4} cm)\n",
            self.runs,
            self.seed,
            self.duration_s,
            100.0 * self.nominal_success,
            100.0 * self.robust_success,
            100.0 * self.robust_worst_max_x1_m
        )
    }
}
