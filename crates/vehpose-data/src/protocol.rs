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
    /// How a window reaches the protocol's frames (left out of the JSON for the default,
    /// linear resampling of the whole scene).
    #[serde(default, skip_serializing_if = "WindowResampling::is_scene")]
    pub resampling: WindowResampling,
}

/// How the frames of a protocol's windows are made from a scene's.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum WindowResampling {
    /// The scene is resampled to the protocol's rate (positions linearly, SPEC §3), then cut
    /// into windows of `T_in + T_out` frames; the stride counts protocol frames.
    #[default]
    Scene,
    /// Waymo-3DSkelMo's way (their `tbiformer_dataset.py`, SPEC §2a): the scene is cut at
    /// `source_fps` into windows of `source_frames` frames, and each window's coordinates
    /// (joints, box centers and sizes, unwrapped headings) are interpolated by a not-a-knot
    /// cubic spline (scipy's `interp1d(kind="cubic")`) onto `T_in + T_out` frames spread
    /// evenly over the same span, so the protocol's rate is
    /// `(T_in + T_out − 1) · source_fps / (source_frames − 1)`. The stride counts source
    /// frames; groups and vehicles are selected on the source frames.
    Cubic {
        source_fps: f64,
        source_frames: usize,
        /// The stride a segmentation uses unless told otherwise (theirs: 20 frames).
        default_stride: usize,
    },
}

impl WindowResampling {
    fn is_scene(&self) -> bool {
        *self == WindowResampling::Scene
    }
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
            resampling: WindowResampling::Scene,
        }
    }

    /// Waymo-3DSkelMo's windows, on which the paper's numbers are (SPEC §2a): 30 frames at
    /// 10 fps, a new window every 20, each cubic-interpolated to 75 frames (50 observed, 25
    /// forecast) over its 2.9 s, i.e. 74 / 2.9 ≈ 25.52 fps; horizons frames 5 / 15 / 25
    /// (0.20 / 0.59 / 0.98 s).
    pub fn skelmo() -> Self {
        let (source_fps, source_frames) = (10.0, 30);
        let (t_in, t_out) = (50, 25);
        Self {
            name: "skelmo".into(),
            fps: (t_in + t_out - 1) as f64 * source_fps / (source_frames - 1) as f64,
            t_in,
            t_out,
            horizons: vec![5, 15, 25],
            resampling: WindowResampling::Cubic {
                source_fps,
                source_frames,
                default_stride: 20,
            },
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
            resampling: WindowResampling::Scene,
        }
    }

    /// A protocol by name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "native10hz" => Some(Self::native10hz()),
            "skelmo" => Some(Self::skelmo()),
            _ => None,
        }
    }

    /// Frames of one window, T_in + T_out.
    pub fn window(&self) -> usize {
        self.t_in + self.t_out
    }

    /// The rate the scene is put on before it is cut into windows: the protocol's, or for
    /// [`WindowResampling::Cubic`] the source rate.
    pub fn scene_fps(&self) -> f64 {
        match self.resampling {
            WindowResampling::Scene => self.fps,
            WindowResampling::Cubic { source_fps, .. } => source_fps,
        }
    }

    /// Scene frames one window spans (at [`scene_fps`](Self::scene_fps)).
    pub fn scene_window(&self) -> usize {
        match self.resampling {
            WindowResampling::Scene => self.window(),
            WindowResampling::Cubic { source_frames, .. } => source_frames,
        }
    }

    /// The stride of a segmentation unless told otherwise, in scene frames: non-overlapping
    /// windows, or the cubic protocol's own.
    pub fn default_stride(&self) -> usize {
        match self.resampling {
            WindowResampling::Scene => self.window(),
            WindowResampling::Cubic { default_stride, .. } => default_stride,
        }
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
        let stride = protocol.default_stride();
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
        if let WindowResampling::Cubic {
            source_fps,
            source_frames,
            ..
        } = p.resampling
            && !(source_fps.is_finite() && source_fps > 0.0 && source_frames >= 4)
        {
            return bad(format!(
                "a cubic protocol needs a positive source rate and at least 4 source frames per \
                 window (a not-a-knot spline), got {source_fps} Hz and {source_frames}"
            ));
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
