//! What a segmentation records in `segmentation.json` (its settings and the sample counts
//! per condition, split and vehicle threshold) and the paper's Table 1 made from it.

use crate::error::{Error, Result};
use crate::protocol::SegmentConfig;
use serde::{Deserialize, Serialize};

/// The file in a sample folder that describes the segmentation.
pub const REPORT_FILE: &str = "segmentation.json";

/// The thresholds th of the paper's Figure 3, metres.
pub const FIGURE3_THRESHOLDS: [f64; 6] = [5.0, 10.0, 15.0, 20.0, 25.0, 30.0];

/// Number of samples of one condition in one split at one vehicle threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CountRow {
    pub np: usize,
    pub k: usize,
    pub split: crate::scene::Split,
    pub threshold: f64,
    pub count: usize,
}

/// What `segment_set` did: written next to the samples as `segmentation.json`, read back by
/// `vehpose stats`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentationReport {
    pub format: String,
    pub version: u32,
    pub config: SegmentConfig,
    pub split_seed: u64,
    pub split_fractions: [f64; 2],
    pub source_manifest_hash: String,
    /// The joint layout of the scene set's poses (left out for the SPEC §1 one).
    #[serde(default, skip_serializing_if = "is_mrt")]
    pub skeleton: crate::skeleton::Skeleton,
    pub scenes_per_split: std::collections::BTreeMap<String, usize>,
    /// Counts at the configured threshold (the written samples) and at every Figure 3
    /// threshold, per condition and split.
    pub counts: Vec<CountRow>,
    /// Notes for the user (scenes too short, scenes without pedestrians, ...).
    pub notes: Vec<String>,
}

fn is_mrt(s: &crate::skeleton::Skeleton) -> bool {
    *s == crate::skeleton::Skeleton::Mrt
}

impl SegmentationReport {
    /// Samples of (np, k) in `split` at threshold `th` (0 when not counted).
    pub fn count(&self, np: usize, k: usize, split: crate::scene::Split, th: f64) -> usize {
        self.counts
            .iter()
            .find(|r| r.np == np && r.k == k && r.split == split && r.threshold == th)
            .map_or(0, |r| r.count)
    }
}

/// Reads `segmentation.json` of a sample folder.
pub fn read_report(dir: &std::path::Path) -> Result<SegmentationReport> {
    let path = dir.join(REPORT_FILE);
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::Format {
        path,
        message: e.to_string(),
    })
}

/// The paper's Table 1 as Markdown: samples per K (rows) × N_p (columns), each cell
/// "train + validation", at the configured vehicle threshold.
pub fn table1_markdown(report: &SegmentationReport) -> String {
    use crate::scene::Split;
    use std::fmt::Write;
    let c = &report.config;
    let th = c.vehicle_radius;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Number of segmented samples (train + validation) with N_p pedestrians and K vehicles \
         within {th} m ({} protocol: {} fps, {} + {} frames, stride {}, group radius {} m).\n",
        c.protocol.name,
        c.protocol.fps,
        c.protocol.t_in,
        c.protocol.t_out,
        c.stride,
        c.group_radius
    );
    let _ = write!(s, "| K \\ N_p |");
    for np in 1..=c.max_peds {
        let _ = write!(s, " {np} |");
    }
    let _ = write!(s, "\n|---|");
    for _ in 1..=c.max_peds {
        let _ = write!(s, "---|");
    }
    s.push('\n');
    for k in 0..=c.max_vehicles {
        let _ = write!(s, "| {k} |");
        for np in 1..=c.max_peds {
            let _ = write!(
                s,
                " {} + {} |",
                report.count(np, k, Split::Train, th),
                report.count(np, k, Split::Validation, th)
            );
        }
        s.push('\n');
    }
    s
}

/// Table 1 as CSV: one row per (N_p, K) with train, validation and test counts at the
/// configured threshold.
pub fn table1_csv(report: &SegmentationReport) -> String {
    use crate::scene::Split;
    let c = &report.config;
    let th = c.vehicle_radius;
    let mut s = String::from("n_pedestrians,n_vehicles,threshold_m,train,validation,test\n");
    for np in 1..=c.max_peds {
        for k in 0..=c.max_vehicles {
            s.push_str(&format!(
                "{np},{k},{th},{},{},{}\n",
                report.count(np, k, Split::Train, th),
                report.count(np, k, Split::Validation, th),
                report.count(np, k, Split::Test, th)
            ));
        }
    }
    s
}
