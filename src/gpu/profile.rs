//! Opt-in per-kernel timing (`ROPE_PROFILE=1`): every dispatch is submitted and
//! waited for on its own, so its wall time is the kernel's. That serialises the
//! device and adds a submission per dispatch, so profiled runs are slower than
//! real ones; the table says where the time goes, not how long a step takes.

use std::collections::HashMap;
use std::time::Duration;

/// Environment variable that turns profiling on for devices opened after it is set.
pub const PROFILE_ENV: &str = "ROPE_PROFILE";

/// Time and dispatch count per (shader, entry point).
#[derive(Default)]
pub struct Profile {
    entries: HashMap<(&'static str, &'static str), (Duration, u64)>,
}

/// One row of a profile report.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileRow {
    pub shader: &'static str,
    pub entry: &'static str,
    pub seconds: f64,
    pub dispatches: u64,
}

impl Profile {
    pub fn record(&mut self, shader: &'static str, entry: &'static str, time: Duration) {
        let e = self.entries.entry((shader, entry)).or_default();
        e.0 += time;
        e.1 += 1;
    }

    /// Rows by descending time.
    pub fn rows(&self) -> Vec<ProfileRow> {
        let mut rows: Vec<ProfileRow> = self
            .entries
            .iter()
            .map(|(&(shader, entry), &(time, dispatches))| ProfileRow {
                shader,
                entry,
                seconds: time.as_secs_f64(),
                dispatches,
            })
            .collect();
        rows.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
        rows
    }

    pub fn clear(&mut self) {
        self.entries.clear();
    }
}

/// The rows as an aligned text table with each kernel's share of the total.
pub fn format_profile(rows: &[ProfileRow]) -> String {
    let total: f64 = rows.iter().map(|r| r.seconds).sum();
    let mut out = format!(
        "{:<40} {:>9} {:>6} {:>10}\n",
        "kernel", "ms", "%", "dispatches"
    );
    for r in rows {
        out += &format!(
            "{:<40} {:>9.1} {:>6.1} {:>10}\n",
            format!("{}::{}", r.shader, r.entry),
            r.seconds * 1e3,
            100.0 * r.seconds / total.max(f64::MIN_POSITIVE),
            r.dispatches
        );
    }
    out + &format!("{:<40} {:>9.1}\n", "total", total * 1e3)
}
