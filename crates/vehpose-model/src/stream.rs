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
//! for `timeout` is dropped. Each frame also gives, for every forecast pedestrian and every
//! vehicle seen then, the closest approach of the forecast body to the vehicle's future
//! extrapolated at constant speed and yaw rate, and a flag below a margin
//! ([`vehpose_data::risk`], where the assumption is written down).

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
    /// A pedestrian–vehicle pair is flagged when the forecast body comes closer than this
    /// to the extrapolated vehicle (m).
    pub risk_margin_m: f64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self {
            max_gap_s: MAX_GAP_S,
            timeout_s: 1.0,
            risk_margin_m: vehpose_data::risk::MARGIN_M,
        }
    }
}

/// How close a forecast pedestrian comes to a vehicle seen at the frame, whose future is
/// extrapolated at constant speed and yaw rate ([`vehpose_data::risk`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Risk {
    pub pedestrian: String,
    pub vehicle: String,
    /// Least distance between a forecast joint and the box over the horizon, metres.
    pub distance_m: f64,
    /// When, seconds after the frame.
    pub time_s: f64,
    /// The closest point of the body then (world frame).
    pub point: [f64; 3],
    /// `distance_m` below the margin.
    pub flagged: bool,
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
    /// Every forecast pedestrian (its first group's forecast) against every vehicle seen at
    /// this frame.
    pub risks: Vec<Risk>,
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
        Self::with_cutter(model, WindowCutter::new(spec)?, opts, device, label)
    }

    /// The forecaster of `model` with windows cut by `cutter` (its rate the model's), for a
    /// model without a run folder (benchmarks); `label` names it in errors.
    pub fn with_cutter(
        model: VehPoseModel,
        cutter: WindowCutter,
        opts: StreamOptions,
        device: &Device,
        label: &Path,
    ) -> Result<Self> {
        let gap_ok = opts.max_gap_s.is_finite() && opts.max_gap_s >= 0.0;
        let timeout_ok = opts.timeout_s.is_finite() && opts.timeout_s > 0.0;
        let margin_ok = opts.risk_margin_m.is_finite() && opts.risk_margin_m >= 0.0;
        if !(gap_ok && timeout_ok && margin_ok) {
            return Err(Error::config(
                label,
                format!(
                    "the stream's gap limit must be ≥ 0 s, its timeout > 0 s and its risk \
                     margin ≥ 0 m, got {} s, {} s and {} m",
                    opts.max_gap_s, opts.timeout_s, opts.risk_margin_m
                ),
            ));
        }
        if model.config().t_in != cutter.t_in() {
            return Err(Error::config(
                label,
                format!(
                    "the windows are {} frames but the network reads {}",
                    cutter.t_in(),
                    model.config().t_in
                ),
            ));
        }
        Ok(Self {
            fps: cutter.fps(),
            model,
            cutter,
            device: device.clone(),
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
        let groups: Vec<GroupForecast> = cuts
            .into_iter()
            .zip(poses)
            .map(|(c, poses)| GroupForecast {
                pedestrians: c.pedestrians,
                vehicles: c.vehicles,
                poses,
            })
            .collect();
        Ok(FrameForecast {
            timestamp_us: now,
            tracked: self.pedestrians.len(),
            served,
            risks: self.risks(now, &groups),
            groups,
        })
    }

    /// The [`Risk`] of every forecast pedestrian against every vehicle seen at `now`.
    fn risks(&self, now: i64, groups: &[GroupForecast]) -> Vec<Risk> {
        let t_out = groups
            .first()
            .map_or(0, |g| g.poses.first().map_or(0, Vec::len));
        let mut seen = HashSet::new();
        let mut out = Vec::new();
        for (id, h) in &self.vehicles {
            let n = h.samples.len();
            let Some(&(t_last, last)) = h.samples.back().filter(|s| s.0 == now) else {
                continue;
            };
            let (t_prev, prev) = if n >= 2 {
                h.samples[n - 2]
            } else {
                (t_last, last)
            };
            let dt = (t_last - t_prev) as f64 / US_PER_S;
            let boxes: Vec<VehicleBox> = (1..=t_out)
                .map(|k| vehpose_data::risk::extrapolate(&prev, &last, dt, k as f64 / self.fps))
                .collect();
            seen.clear();
            for g in groups {
                for (p, track) in g.pedestrians.iter().zip(&g.poses) {
                    if !seen.insert(p.as_str()) {
                        continue;
                    }
                    let Some(a) = vehpose_data::risk::closest_approach(track, &boxes) else {
                        continue;
                    };
                    out.push(Risk {
                        pedestrian: p.clone(),
                        vehicle: id.clone(),
                        distance_m: a.distance_m,
                        time_s: a.frame as f64 / self.fps,
                        point: a.point,
                        flagged: a.distance_m < self.opts.risk_margin_m,
                    });
                }
            }
        }
        out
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
            interactions: Default::default(),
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
            if !v.bbox.is_valid() {
                return bad(format!(
                    "vehicle {:?}: a box value is not finite or a size is negative ({:?})",
                    v.id, v.bbox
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

/// What a [`replay`] did: frames and scenes replayed, pedestrians served (in at least one
/// forecast, counted per scene), and each frame's latency.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayStats {
    pub scenes: usize,
    pub frames: usize,
    pub served: usize,
    /// Seconds [`Forecaster::push`] took, per frame in replay order.
    pub latencies_s: Vec<f64>,
}

impl ReplayStats {
    /// The `q`-quantile (0 ..= 1, nearest rank) of the frame latencies, seconds (0 without
    /// frames).
    pub fn latency_quantile(&self, q: f64) -> f64 {
        let mut l = self.latencies_s.clone();
        if l.is_empty() {
            return 0.0;
        }
        l.sort_by(f64::total_cmp);
        let rank = ((q.clamp(0.0, 1.0) * l.len() as f64).ceil() as usize).clamp(1, l.len());
        l[rank - 1]
    }
}

/// Replays every scene of `set` through `forecaster` as if live (each scene a new log; with
/// `realtime`, frames are given at their own pace), calling `each(scene id, forecast,
/// latency in seconds)` after every frame.
pub fn replay(
    forecaster: &mut Forecaster,
    set: &vehpose_data::format::SceneSet,
    realtime: bool,
    mut each: impl FnMut(&str, &FrameForecast, f64) -> Result<()>,
) -> Result<ReplayStats> {
    crate::eval::check_skeleton(forecaster.model.config(), set.skeleton(), set.dir())?;
    let mut stats = ReplayStats::default();
    for i in 0..set.len() {
        let scene = set.read_scene(i)?;
        forecaster.reset();
        let mut served = HashSet::new();
        let start = std::time::Instant::now();
        let t0 = scene.timestamps_us.first().copied().unwrap_or(0);
        for frame in scene_frames(&scene) {
            if realtime {
                let due = std::time::Duration::from_micros((frame.timestamp_us - t0) as u64);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            let t = std::time::Instant::now();
            let out = forecaster.push(&frame)?;
            let latency = t.elapsed().as_secs_f64();
            stats.latencies_s.push(latency);
            served.extend(out.groups.iter().flat_map(|g| g.pedestrians.clone()));
            each(&scene.id, &out, latency)?;
            stats.frames += 1;
        }
        stats.served += served.len();
        stats.scenes += 1;
    }
    Ok(stats)
}
