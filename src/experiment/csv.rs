//! CSV tables of closed-loop ticks (the Fig. 7 recordings until MCAP recording lands).

use std::io::Write;
use std::path::Path;

use super::closed_loop::TickRow;

/// Writes one row per tick; refuses to overwrite an existing file.
pub fn write_ticks(path: &Path, ticks: &[TickRow]) -> std::io::Result<()> {
    let file = std::fs::OpenOptions::new().write(true).create_new(true).open(path)?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "t_s,x1_true_m,v1_true_m_s,x1_est_m,v1_est_m_s,u_n,u_qp_n,mu_m_s2,delta,v,h,status,fallback,dac")?;
    for t in ticks {
        let r = &t.report;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{:?},{},{}",
            t.t_s,
            t.x1_true_m,
            t.v1_true_m_s,
            t.x1_est_m,
            t.v1_est_m_s,
            r.u[0],
            r.u_qp[0],
            r.mu[0],
            r.delta_slack,
            r.v,
            r.h,
            r.status,
            r.fallback,
            t.dac
        )?;
    }
    w.flush()
}
