//! `vehpose export`: sample sets in other programs' formats.

use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use vehpose_data::export::{ExportOptions, export_tbiformer};
use vehpose_data::samples::Condition;

use crate::options;

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(subcommand)]
    format: ExportFormat,
}

#[derive(Subcommand, Debug)]
enum ExportFormat {
    /// The TBIFormer reference's arrays, `{split}_{P}_{T}_15.npy` float32 [N, P, T, 45] per
    /// split (train, validation, test): centred on the group's mean pelvis over the window,
    /// +0.9 m height, y and z swapped (y up), as Waymo-3DSkelMo's tbiformer_dataset.py
    /// writes them; and `{split}_{P}_{T}_vehicles_{K}.npy` [N, K, T, 8, 3], the box corners
    /// under the same transform. Their `validation` (the paper's test set) is our `test`.
    Tbiformer(TbiformerArgs),
}

#[derive(Args, Debug)]
struct TbiformerArgs {
    /// A sample folder (the output of `vehpose segment`).
    #[arg(long)]
    samples: PathBuf,
    /// The condition N_p,K.
    #[arg(long, value_parser = options::condition)]
    condition: Condition,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Apply their augmentation (36 rotations about the vertical × scales 0.9/1/1.1 + 1 cm
    /// noise, each sample followed by its 108 copies), seeded.
    #[arg(long, value_name = "SEED")]
    augment: Option<u64>,
    /// Replace an earlier export at --out.
    #[arg(long)]
    overwrite: bool,
}

pub fn export(a: &ExportArgs) -> Result<()> {
    match &a.format {
        ExportFormat::Tbiformer(t) => {
            let opts = ExportOptions {
                augment: t.augment,
                overwrite: t.overwrite,
            };
            let report = export_tbiformer(&t.samples, t.condition, &t.out, &opts)?;
            println!(
                "TBIFormer arrays of {} ({} frames, protocol {}, skeleton {}) → {}",
                report.condition,
                report.frames,
                report.protocol,
                report.skeleton,
                t.out.display()
            );
            for f in &report.files {
                println!("  {:<32} {:?}", f.file, f.shape);
            }
            Ok(())
        }
    }
}
