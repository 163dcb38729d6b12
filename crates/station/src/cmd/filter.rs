//! `selvedge filter one-euro`: the One Euro filter (Casiez et al. 2012) over a
//! `timestamp_s,value` CSV on standard input, written with a `filtered` column.

use anyhow::Result;
use clap::{Args, Subcommand};
use selvedge_perception::filters::one_euro::{filter_csv, RateSource};
use selvedge_perception::OneEuroParams;

/// Arguments of `selvedge filter`.
#[derive(Args, Debug, Clone)]
pub struct FilterArgs {
    #[command(subcommand)]
    pub which: FilterKind,
}

/// The available filters.
#[derive(Subcommand, Debug, Clone)]
pub enum FilterKind {
    /// One Euro filter: reads `timestamp_s,value` from stdin, writes `timestamp_s,value,filtered`.
    OneEuro(OneEuroArgs),
}

/// Arguments of `selvedge filter one-euro`.
#[derive(Args, Debug, Clone)]
pub struct OneEuroArgs {
    /// Minimum cutoff frequency (Hz).
    #[arg(long, default_value_t = 1.0)]
    pub mincutoff: f64,
    /// Speed coefficient β.
    #[arg(long, default_value_t = 0.0)]
    pub beta: f64,
    /// Cutoff of the derivative filter (Hz).
    #[arg(long, default_value_t = 1.0)]
    pub dcutoff: f64,
    /// Fixed sampling rate (Hz); without it the rate comes from the timestamps.
    #[arg(long)]
    pub freq: Option<f64>,
}

/// Runs the command.
pub fn run(a: FilterArgs) -> Result<()> {
    let FilterKind::OneEuro(o) = a.which;
    let params = OneEuroParams {
        freq_hz: o.freq.unwrap_or(OneEuroParams::default().freq_hz),
        min_cutoff_hz: o.mincutoff,
        beta: o.beta,
        d_cutoff_hz: o.dcutoff,
    };
    let rate = if o.freq.is_some() { RateSource::Fixed } else { RateSource::Timestamps };
    let stdin = std::io::stdin();
    filter_csv(stdin.lock(), std::io::stdout().lock(), &params, rate, "<stdin>")?;
    Ok(())
}
