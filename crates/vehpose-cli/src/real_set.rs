//! `vehpose real-set`: the real evaluation set in one command
//! (`vehpose_data::real_set::build_real_set`).

use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vehpose_data::real_set::{DEFAULT_REAL_DIR, RealSetOptions, build_real_set};

#[derive(Args, Debug)]
pub struct RealSetArgs {
    /// The real data folder: Waymo Open Motion *.tfrecord, Argoverse 2 log folders, Waymo v2
    /// segments, CMU *.bvh (the layout of ../shared/data/real; default: that folder when it
    /// exists).
    #[arg(long)]
    real: Option<PathBuf>,
    /// Output folder: real_set.json, scenes/ (the lifted 10 Hz scene set), samples/ (its
    /// samples, all in the test split).
    #[arg(long)]
    out: PathBuf,
    /// Replace an earlier real set at --out.
    #[arg(long)]
    overwrite: bool,
}

pub fn real_set(a: &RealSetArgs) -> Result<()> {
    let real = match &a.real {
        Some(r) => r.clone(),
        None if Path::new(DEFAULT_REAL_DIR).is_dir() => PathBuf::from(DEFAULT_REAL_DIR),
        None => bail!(
            "--real DIR is required here: the default {DEFAULT_REAL_DIR} does not exist \
             (relative to the current folder {})",
            std::env::current_dir()
                .map(|d| d.display().to_string())
                .unwrap_or_else(|_| "?".into())
        ),
    };
    let t0 = Instant::now();
    let opts = RealSetOptions {
        overwrite: a.overwrite,
        ..RealSetOptions::new(real)
    };
    let report = build_real_set(&opts, &a.out)
        .with_context(|| format!("building the real set into {}", a.out.display()))?;
    print!("{report}");
    println!(
        "wrote {} in {:.2} s",
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
