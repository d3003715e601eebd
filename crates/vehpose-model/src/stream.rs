//! Online forecasting for a driving stack (issue 18): a [`Forecaster`] takes the tracks of
//! one frame at a time and returns, for every group of N_p pedestrians with enough history
//! and its K vehicles, the run's forecast of the next `T_out` frames.
//!
//! Each track keeps a short history of its own observations (a ring of at most the window's
//! span plus the gap limit). At every frame the `T_in` times that end at the frame, spaced at
//! the run's rate, are filled from each history as [`resample`](vehpose_data::resample)
//! does: an observation at the time is copied, two observations at most the gap limit apart
//! are interpolated (positions linearly, headings along the shorter arc), anything else is
//! absent. So an input at another rate than the run's is resampled on the fly, short gaps
//! and occlusions are bridged once the track is seen again, long ones are not, and a track
//! not seen at the current frame gets no forecast (nothing is extrapolated). Groups and vehicles are then chosen by the
//! run's [`WindowCutter`], the same code `vehpose predict` cuts scene sets with, so a
//! replayed scene gives the offline forecasts wherever both have a window. A track not seen
//! for `timeout` is dropped.

use std::collections::{BTreeMap, HashSet, VecDeque};
use std::path::Path;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use vehpose_data::geometry::VehicleBox;
use vehpose_data::resample::{MAX_GAP_S, resample_track};
use vehpose_data::scene::US_PER_S;
use vehpose_data::skeleton::Pose;
use vehpose_data::{PedestrianTrack, Scene, VehicleTrack};

use crate::VehPoseModel;
use crate::error::{Error, Result};
use crate::eval::{Forecast, forecast};
use crate::run::{RunSpec, load_run_model};
use crate::scene_forecast::WindowCutter;

/// One pedestrian in a frame: its track id and its 15 joints (world frame, metres, z up, in
/// the run's skeleton), or `None` when the tracker knows it but did not see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PedestrianObservation {
    pub id: String,
    pub pose: Option<Pose>,
}

/// One vehicle in a frame: its track id and its box (world frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleObservation {
    pub id: String,
    pub bbox: VehicleBox,
}

/// The tracks of one frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Frame {
    pub timestamp_us: i64,
    pub pedestrians: Vec<PedestrianObservation>,
    pub vehicles: Vec<VehicleObservation>,
}

/// Settings of a [`Forecaster`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamOptions {
    /// Longest time between two observations of a track that is interpolated across (s);
    /// the resampling default.
    pub max_gap_s: f64,
    /// A track not observed for this long is dropped (s).
    pub timeout_s: f64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self {
            max_gap_s: MAX_GAP_S,
            timeout_s: 1.0,
        }
    }
}

/// The forecast of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupForecast {
    /// Pedestrian ids, in group order (the order of `poses`).
    pub pedestrians: Vec<String>,
    /// Vehicle ids, nearest first.
    pub vehicles: Vec<String>,
    /// `[P][T_out][15][3]`, world frame, at the run's rate after the frame.
    pub poses: Forecast,
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameForecast {
    pub timestamp_us: i64,
    pub groups: Vec<GroupForecast>,
    /// Pedestrians tracked now (with history, seen or not at this frame).
    pub tracked: usize,
    /// Distinct pedestrians in at least one forecast group.
    pub served: usize,
}

/// One track's recent observations, oldest first.
#[derive(Debug, Clone)]
struct History<T> {
    samples: VecDeque<(i64, T)>,
}

impl<T> History<T> {
    fn new() -> Self {
        Self {
            samples: VecDeque::new(),
        }
    }

    fn last_us(&self) -> Option<i64> {
        self.samples.back().map(|s| s.0)
    }

    /// Forgets what no window at or after `now` can use: observations before `keep_from`,
    /// except the last of them (the left end of an interpolation into the window).
    fn trim(&mut self, keep_from: i64) {
        while self.samples.len() > 1 && self.samples[1].0 <= keep_from {
            self.samples.pop_front();
        }
    }
}

impl<T: vehpose_data::resample::Interpolate> History<T> {
    /// The track on the times `grid`, as `resample` fills them.
    fn on(&self, grid: &[i64], max_gap_us: i64) -> Vec<Option<T>> {
        let (t, v): (Vec<i64>, Vec<Option<T>>) =
            self.samples.iter().map(|&(t, v)| (t, Some(v))).unzip();
        resample_track(&t, &v, grid, max_gap_us)
    }
}

/// The streaming forecaster of a trained run (see the module docs).
pub struct Forecaster {
    model: VehPoseModel,
    cutter: WindowCutter,
    device: Device,
    fps: f64,
    opts: StreamOptions,
    pedestrians: BTreeMap<String, History<Pose>>,
    vehicles: BTreeMap<String, History<VehicleBox>>,
    last_us: Option<i64>,
    label: std::path::PathBuf,
}

impl Forecaster {
    /// The forecaster of the run at `run` (its best checkpoint, or the last with `last`).
    pub fn new(run: &Path, last: bool, opts: StreamOptions, device: &Device) -> Result<Self> {
        let spec = RunSpec::load(run)?;
        let model = load_run_model(run, last, device)?;
        Self::with_model(model, &spec, opts, device, run)
    }

    /// The forecaster of `model` trained as `spec`.
    pub fn with_model(
        model: VehPoseModel,
        spec: &RunSpec,
        opts: StreamOptions,
        device: &Device,
        label: &Path,
    ) -> Result<Self> {
        let gap_ok = opts.max_gap_s.is_finite() && opts.max_gap_s >= 0.0;
        let timeout_ok = opts.timeout_s.is_finite() && opts.timeout_s > 0.0;
        if !(gap_ok && timeout_ok) {
            return Err(Error::config(
                label,
                format!(
                    "the stream's gap limit must be ≥ 0 s and its timeout > 0 s, got {} and {}",
                    opts.max_gap_s, opts.timeout_s
                ),
            ));
        }
        Ok(Self {
            model,
            cutter: WindowCutter::new(spec)?,
            device: device.clone(),
            fps: spec.protocol.fps,
            opts,
            pedestrians: BTreeMap::new(),
            vehicles: BTreeMap::new(),
            last_us: None,
            label: label.to_path_buf(),
        })
    }

    /// Forgets every track (a new log).
    pub fn reset(&mut self) {
        self.pedestrians.clear();
        self.vehicles.clear();
        self.last_us = None;
    }

    /// Takes one frame's tracks and returns the forecasts of every group that has `T_in`
    /// frames of history ending at this frame. Errors for a frame not after the previous one,
    /// an id twice in the frame (or as both a pedestrian and a vehicle), a value that is not
    /// finite; the forecaster is unchanged then.
    pub fn push(&mut self, frame: &Frame) -> Result<FrameForecast> {
        self.check(frame)?;
        let now = frame.timestamp_us;
        self.last_us = Some(now);
        for p in &frame.pedestrians {
            if let Some(pose) = p.pose {
                let h = self
                    .pedestrians
                    .entry(p.id.clone())
                    .or_insert_with(History::new);
                h.samples.push_back((now, pose));
            }
        }
        for v in &frame.vehicles {
            let h = self
                .vehicles
                .entry(v.id.clone())
                .or_insert_with(History::new);
            h.samples.push_back((now, v.bbox));
        }
        let timeout = (self.opts.timeout_s * US_PER_S).round() as i64;
        let grid = self.grid(now);
        let keep_from = grid[0] - self.max_gap_us();
        self.pedestrians
            .retain(|_, h| h.last_us().is_some_and(|t| now - t <= timeout));
        self.vehicles
            .retain(|_, h| h.last_us().is_some_and(|t| now - t <= timeout));
        self.pedestrians
            .values_mut()
            .for_each(|h| h.trim(keep_from));
        self.vehicles.values_mut().for_each(|h| h.trim(keep_from));
        let crop = self.window_scene(&grid);
        let cuts = self.cutter.cut(&crop);
        let windows: Vec<_> = cuts.iter().map(|c| c.window.clone()).collect();
        let poses = forecast(&self.model, &windows, &self.label, &self.device)?;
        let served: HashSet<&str> = cuts
            .iter()
            .flat_map(|c| c.pedestrians.iter().map(String::as_str))
            .collect();
        let served = served.len();
        Ok(FrameForecast {
            timestamp_us: now,
            tracked: self.pedestrians.len(),
            served,
            groups: cuts
                .into_iter()
                .zip(poses)
                .map(|(c, poses)| GroupForecast {
                    pedestrians: c.pedestrians,
                    vehicles: c.vehicles,
                    poses,
                })
                .collect(),
        })
    }

    fn max_gap_us(&self) -> i64 {
        (self.opts.max_gap_s * US_PER_S).round() as i64
    }

    /// The `T_in` times at the run's rate that end at `now`.
    fn grid(&self, now: i64) -> Vec<i64> {
        let t_in = self.cutter.t_in();
        (0..t_in)
            .map(|k| now - (((t_in - 1 - k) as f64) * US_PER_S / self.fps).round() as i64)
            .collect()
    }

    /// Every track on `grid`, as a scene of `T_in` frames (tracks by id).
    fn window_scene(&self, grid: &[i64]) -> Scene {
        let gap = self.max_gap_us();
        Scene {
            id: "stream".into(),
            source: "stream".into(),
            split: None,
            timestamps_us: grid.to_vec(),
            pedestrians: self
                .pedestrians
                .iter()
                .map(|(id, h)| PedestrianTrack {
                    id: id.clone(),
                    poses: h.on(grid, gap),
                })
                .collect(),
            vehicles: self
                .vehicles
                .iter()
                .map(|(id, h)| VehicleTrack {
                    id: id.clone(),
                    category: None,
                    boxes: h.on(grid, gap),
                })
                .collect(),
            box_tracks: Vec::new(),
        }
    }

    /// The checks of [`push`](Self::push), before anything changes.
    fn check(&self, frame: &Frame) -> Result<()> {
        let t = frame.timestamp_us;
        let bad = |message: String| {
            Err(Error::Frame {
                timestamp_us: t,
                message,
            })
        };
        if let Some(last) = self.last_us
            && t <= last
        {
            return bad(format!(
                "out of order: the previous frame was at {last} µs (frames must come in \
                 increasing time)"
            ));
        }
        let mut ids = HashSet::new();
        for id in frame
            .pedestrians
            .iter()
            .map(|p| &p.id)
            .chain(frame.vehicles.iter().map(|v| &v.id))
        {
            if !ids.insert(id.as_str()) {
                return bad(format!("track {id:?} appears twice in the frame"));
            }
        }
        for p in &frame.pedestrians {
            if let Some(pose) = &p.pose
                && let Some(j) = pose.iter().position(|q| q.iter().any(|x| !x.is_finite()))
            {
                return bad(format!(
                    "pedestrian {:?}: joint {j} is not finite ({:?})",
                    p.id, pose[j]
                ));
            }
        }
        for v in &frame.vehicles {
            let b = &v.bbox;
            let values = [
                b.center[0],
                b.center[1],
                b.center[2],
                b.length,
                b.width,
                b.height,
            ];
            if values.iter().chain([&b.heading]).any(|x| !x.is_finite()) {
                return bad(format!(
                    "vehicle {:?}: a box value is not finite ({b:?})",
                    v.id
                ));
            }
        }
        Ok(())
    }
}

/// The frames of a scene as a tracker would give them: at each time-base frame the
/// pedestrians and vehicles present there (absent ones are left out).
pub fn scene_frames(scene: &Scene) -> Vec<Frame> {
    (0..scene.num_frames())
        .map(|f| Frame {
            timestamp_us: scene.timestamps_us[f],
            pedestrians: scene
                .pedestrians
                .iter()
                .filter_map(|p| {
                    p.poses[f].map(|pose| PedestrianObservation {
                        id: p.id.clone(),
                        pose: Some(pose),
                    })
                })
                .collect(),
            vehicles: scene
                .vehicles
                .iter()
                .filter_map(|v| {
                    v.boxes[f].map(|bbox| VehicleObservation {
                        id: v.id.clone(),
                        bbox,
                    })
                })
                .collect(),
        })
        .collect()
}
