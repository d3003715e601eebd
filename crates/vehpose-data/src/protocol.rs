//! A forecasting protocol (frame rate, observed and forecast frames, horizons; SPEC §3) and
//! the settings of a segmentation (stride, group radius, vehicle threshold; paper §2.2).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Frame rate and lengths of a forecasting protocol (SPEC §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Short name (`paper`, `native10hz`).
    pub name: String,
    /// Frame rate in Hz.
    pub fps: f64,
    /// Observed frames T_in.
    pub t_in: usize,
    /// Predicted frames T_out.
    pub t_out: usize,
    /// Evaluation horizons as 1-based future frame numbers (frame 5 = 0.2 s at 25 fps).
    pub horizons: Vec<usize>,
}

impl Protocol {
    /// The paper's protocol: 25 fps, 50 frames (2 s) in, 25 frames (1 s) out, horizons
    /// 0.2 / 0.6 / 1.0 s = frames 5 / 15 / 25.
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            fps: 25.0,
            t_in: 50,
            t_out: 25,
            horizons: vec![5, 15, 25],
        }
    }

    /// Waymo's native rate: 10 Hz, 20 in, 10 out, horizons frames 2 / 6 / 10.
    pub fn native10hz() -> Self {
        Self {
            name: "native10hz".into(),
            fps: 10.0,
            t_in: 20,
            t_out: 10,
            horizons: vec![2, 6, 10],
        }
    }

    /// A protocol by name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "native10hz" => Some(Self::native10hz()),
            _ => None,
        }
    }

    /// Frames of one window, T_in + T_out.
    pub fn window(&self) -> usize {
        self.t_in + self.t_out
    }
}

/// Parameters of the segmentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentConfig {
    pub protocol: Protocol,
    /// Frames between window starts; default: the window length (non-overlapping windows).
    pub stride: usize,
    /// Group radius: keep a group when R < this, metres (paper: 18 m, from UMPM).
    pub group_radius: f64,
    /// Vehicle selection threshold th, metres (paper: 15 m).
    pub vehicle_radius: f64,
    /// Largest group size N_p (4 for the statistics).
    pub max_peds: usize,
    /// Largest vehicle count K.
    pub max_vehicles: usize,
}

/// The paper's group radius: a group is kept when R (Eq. 1) is below it (m).
pub const GROUP_RADIUS_M: f64 = 18.0;
/// The paper's vehicle selection threshold th (m).
pub const VEHICLE_RADIUS_M: f64 = 15.0;
/// The largest group size N_p of the paper's conditions.
pub const MAX_PEDS: usize = 4;
/// The largest vehicle count K of the paper's conditions.
pub const MAX_VEHICLES: usize = 4;

impl SegmentConfig {
    /// The paper's settings for `protocol`.
    pub fn new(protocol: Protocol) -> Self {
        let stride = protocol.window();
        Self {
            protocol,
            stride,
            group_radius: GROUP_RADIUS_M,
            vehicle_radius: VEHICLE_RADIUS_M,
            max_peds: MAX_PEDS,
            max_vehicles: MAX_VEHICLES,
        }
    }

    /// Checks that every parameter is usable.
    pub fn validate(&self) -> Result<()> {
        let p = &self.protocol;
        let bad = |m: String| Err(Error::Invalid(m));
        if !(p.fps.is_finite() && p.fps > 0.0) {
            return bad(format!(
                "protocol frame rate must be positive, got {}",
                p.fps
            ));
        }
        if p.t_in < 2 || p.t_out < 1 {
            return bad(format!(
                "protocol needs at least 2 observed and 1 future frame, got {} and {}",
                p.t_in, p.t_out
            ));
        }
        if let Some(h) = p.horizons.iter().find(|&&h| h == 0 || h > p.t_out) {
            return bad(format!("horizon frame {h} is outside 1..={}", p.t_out));
        }
        if self.stride == 0 {
            return bad("stride must be at least 1 frame".into());
        }
        if !(self.group_radius > 0.0 && self.vehicle_radius >= 0.0) {
            return bad("group and vehicle radii must be positive".into());
        }
        if self.max_peds == 0 {
            return bad("max-peds must be at least 1".into());
        }
        Ok(())
    }
}
