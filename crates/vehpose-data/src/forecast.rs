//! A sample with its forecasts, as the figures (paper Figure 5) and the viewer show it: the
//! observed and true poses, the vehicles' corners and one labelled, coloured forecast per
//! network. Plain data, so that the viewer and the figures share it without depending on
//! each other or on a plotting crate.

use crate::geometry::NUM_CORNERS;
use crate::skeleton::NUM_JOINTS;

/// One pose per frame of a pedestrian: `[T][15][3]`, metres, z up.
pub type PoseTrack = Vec<[[f64; 3]; NUM_JOINTS]>;

/// An sRGB colour, `[red, green, blue]`.
pub type Rgb = [u8; 3];

/// Ground truth in the paper's Figure 5 (green).
pub const TRUTH_COLOUR: Rgb = [0, 158, 60];
/// The pedestrian-only baseline, TBIFormer (blue).
pub const BASELINE_COLOUR: Rgb = [31, 90, 220];
/// Ours, the vehicle-conditioned network (red).
pub const OURS_COLOUR: Rgb = [220, 30, 30];
/// A pedestrian–vehicle pair flagged at risk by a forecast (orange).
pub const RISK_COLOUR: Rgb = [255, 140, 0];

/// How close a forecast pedestrian comes to a vehicle of the sample ([`crate::risk`]; the
/// streaming forecaster's risks, `vehpose stream`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairRisk {
    /// Index of the pedestrian in the sample's tracks.
    pub pedestrian: usize,
    /// Index of the vehicle in the sample's vehicles.
    pub vehicle: usize,
    /// Least distance between a forecast joint and the vehicle's box, metres.
    pub distance_m: f64,
    /// When, seconds after the last observed frame.
    pub time_s: f64,
    /// The body's closest point then.
    pub point: [f64; 3],
    /// `distance_m` below the forecaster's margin.
    pub flagged: bool,
}

/// One sample for the paper's Figure 5: the observed and true future poses of its
/// pedestrians, the vehicles' box corners over the whole window, and the forecasts to compare.
#[derive(Debug, Clone, PartialEq)]
pub struct ForecastScene {
    /// Panel title (e.g. scene id and window).
    pub title: String,
    /// `[P]` observed tracks of `T_in` frames.
    pub observed: Vec<PoseTrack>,
    /// `[P]` true futures of `T_out` frames.
    pub truth: Vec<PoseTrack>,
    /// (label, colour, `[P]` forecasts of `T_out` frames).
    pub forecasts: Vec<(String, Rgb, Vec<PoseTrack>)>,
    /// `[K]` vehicles: 8 corners (Waymo order) per frame of the window (`T_in + T_out`).
    pub vehicles: Vec<Vec<[[f64; 3]; NUM_CORNERS]>>,
    /// Frame rate of the tracks.
    pub fps: f64,
    /// 1-based future frames to show (the paper: 0.2 / 0.6 / 1.0 s).
    pub horizons: Vec<usize>,
    /// The joint layout of the poses (which joints the bones join).
    pub skeleton: crate::skeleton::Skeleton,
    /// Pedestrian–vehicle risks of the forecast (stream samples); empty elsewhere.
    pub risks: Vec<PairRisk>,
}

impl ForecastScene {
    /// Observed frames `T_in` (those of the first pedestrian; 0 without pedestrians).
    pub fn t_in(&self) -> usize {
        self.observed.first().map_or(0, |t| t.len())
    }

    /// Corners of vehicle `k` at window frame `f`, clamped to its known frames.
    ///
    /// # Panics
    /// If `k` is out of range or the vehicle has no frames.
    pub fn vehicle_at(&self, k: usize, f: usize) -> &[[f64; 3]; NUM_CORNERS] {
        let track = &self.vehicles[k];
        &track[f.min(track.len() - 1)]
    }
}
