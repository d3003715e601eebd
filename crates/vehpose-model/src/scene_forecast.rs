//! Forecasts outside the sample sets: the observed windows of a scene set, cut as the run's
//! samples were (`vehpose predict` on a scene folder), and the Figure 5 scenes of a run's
//! samples beside a baseline's (`vehpose viz`, `view` and the demo).

use std::path::Path;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use vehpose_data::forecast::{BASELINE_COLOUR, ForecastScene, OURS_COLOUR, PoseTrack};
use vehpose_data::format::SceneSet;
use vehpose_data::geometry::CORNER_VALUES;
use vehpose_data::metrics::jpe_at;
use vehpose_data::protocol::{Protocol, SegmentConfig};
use vehpose_data::resample::{ResampleOptions, resample_scene};
use vehpose_data::samples::SampleSet;
use vehpose_data::scene::Split;
use vehpose_data::segment::{build_sample, needs_resampling, scene_groups};
use vehpose_data::skeleton::POSE_VALUES;
use vehpose_data::{PedestrianTrack, Scene, VehicleTrack};

use crate::VehPoseModel;
use crate::error::{Error, Result};
use crate::eval::{ObservedWindow, forecast_samples};
use crate::run::{RunSpec, load_run_model};
use crate::train::SplitWindows;

/// Where a window cut from a scene set came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowSource {
    pub scene: String,
    /// Last observed frame and its timestamp.
    pub frame: usize,
    pub timestamp_us: i64,
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
}

/// The observed windows of a scene set, their sources (same order), and one line per scene
/// that was too short to give a window.
#[derive(Debug, Clone, Default)]
pub struct SceneWindows {
    pub windows: Vec<ObservedWindow>,
    pub sources: Vec<WindowSource>,
    pub skipped: Vec<String>,
}

/// How a run's observed windows are cut from `T_in` frames of a scene: every group of N_p
/// pedestrians present over them (KD-tree groups and the group radius of the run's samples,
/// as in segmentation, paper Eq. 1) with its K nearest vehicles within the samples' vehicle
/// radius (SPEC §4, on the observed frames only: the future is unknown). Shared by
/// [`scene_windows`] and the streaming forecaster, so both cut the same windows.
#[derive(Debug, Clone)]
pub struct WindowCutter {
    cfg: SegmentConfig,
    condition: vehpose_data::samples::Condition,
}

/// One cut window and the ids of its agents (pedestrians in group order, vehicles nearest
/// first).
#[derive(Debug, Clone, PartialEq)]
pub struct CutWindow {
    pub window: ObservedWindow,
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
}

impl WindowCutter {
    /// The cutter of the run `spec` (its radii are read from its training samples' index).
    pub fn new(spec: &RunSpec) -> Result<Self> {
        let index = SampleSet::open(&spec.samples, spec.condition, Split::Train)?
            .index()
            .clone();
        Ok(Self::with_settings(
            spec.protocol.fps,
            spec.model.t_in,
            spec.condition,
            index.group_radius,
            index.vehicle_radius,
        ))
    }

    /// A cutter of `t_in` frames at `fps` for `condition`, with these radii (m).
    pub fn with_settings(
        fps: f64,
        t_in: usize,
        condition: vehpose_data::samples::Condition,
        group_radius: f64,
        vehicle_radius: f64,
    ) -> Self {
        let protocol = Protocol {
            name: "observed".into(),
            fps,
            t_in,
            t_out: 0,
            horizons: vec![],
            resampling: Default::default(),
        };
        let mut cfg = SegmentConfig::new(protocol);
        cfg.stride = 1;
        cfg.group_radius = group_radius;
        cfg.vehicle_radius = vehicle_radius;
        cfg.max_peds = condition.np;
        cfg.max_vehicles = condition.k;
        Self { cfg, condition }
    }

    /// The rate of the windows (Hz).
    pub fn fps(&self) -> f64 {
        self.cfg.protocol.fps
    }

    /// Observed frames of a window.
    pub fn t_in(&self) -> usize {
        self.cfg.protocol.t_in
    }

    /// The windows of `crop`, a scene of exactly `T_in` frames at the run's rate.
    pub fn cut(&self, crop: &Scene) -> Vec<CutWindow> {
        let (t_in, c) = (self.t_in(), self.condition);
        let mut out = Vec::new();
        for g in scene_groups(crop, &self.cfg)
            .iter()
            .filter(|g| g.pedestrians.len() == c.np)
        {
            let Some(sample) =
                build_sample(crop, g, c.k, self.cfg.vehicle_radius, &self.cfg.protocol)
            else {
                continue;
            };
            let o = sample.offset;
            let point = |c: &[f32]| -> [f64; 3] { std::array::from_fn(|a| c[a] as f64 + o[a]) };
            let pedestrians = sample
                .poses
                .chunks_exact(t_in * POSE_VALUES)
                .map(|track| {
                    track
                        .chunks_exact(POSE_VALUES)
                        .map(|pose| std::array::from_fn(|j| point(&pose[3 * j..])))
                        .collect()
                })
                .collect();
            let vehicles = sample
                .corners
                .chunks_exact(t_in * CORNER_VALUES)
                .map(|track| {
                    track
                        .chunks_exact(CORNER_VALUES)
                        .map(|c| std::array::from_fn(|k| point(&c[3 * k..])))
                        .collect()
                })
                .collect();
            out.push(CutWindow {
                window: ObservedWindow {
                    pedestrians,
                    vehicles,
                },
                pedestrians: sample.pedestrians,
                vehicles: sample.vehicles,
            });
        }
        out
    }
}

/// The observed windows of the scene set `dir` for the run `spec`: in each scene, the `T_in`
/// frames ending at `frame` (the last frame when `None`; negative counts from the end), cut
/// by the run's [`WindowCutter`].
/// A scene at another rate than the run's is first resampled to it (SPEC §3, as segmentation
/// does), so the window spans the time the network was trained on and `frame` counts frames
/// at the run's rate; for a run of the cubic `skelmo` protocol that is the same frame spacing
/// as its training windows, but a linear rather than a cubic interpolation of the 10 fps
/// source (the window's end is not known yet to fit a spline over it).
pub fn scene_windows(dir: &Path, spec: &RunSpec, frame: Option<i64>) -> Result<SceneWindows> {
    let cutter = WindowCutter::new(spec)?;
    let set = SceneSet::open(dir)?;
    crate::eval::check_skeleton(&spec.model, set.skeleton(), dir)?;
    let t_in = cutter.t_in();
    let fps = spec.protocol.fps;
    let mut out = SceneWindows::default();
    for i in 0..set.len() {
        let scene = set.read_scene(i)?;
        let scene = if needs_resampling(&scene.timestamps_us, fps) {
            resample_scene(&scene, &ResampleOptions::new(fps))?
        } else {
            scene
        };
        let n = scene.num_frames();
        let end = match frame {
            None => n as i64 - 1,
            Some(f) if f < 0 => n as i64 + f,
            Some(f) => f,
        };
        if end < t_in as i64 - 1 || end >= n as i64 {
            out.skipped.push(format!(
                "{}: scene {} has {n} frames, no {t_in} observed frames end at frame {end}; skipped",
                dir.display(),
                scene.id
            ));
            continue;
        }
        let end = end as usize;
        for cut in cutter.cut(&crop(&scene, end + 1 - t_in..end + 1)) {
            out.windows.push(cut.window);
            out.sources.push(WindowSource {
                scene: scene.id.clone(),
                frame: end,
                timestamp_us: scene.timestamps_us[end],
                pedestrians: cut.pedestrians,
                vehicles: cut.vehicles,
            });
        }
    }
    Ok(out)
}

/// The frames `frames` of a scene (its box tracks dropped: segmentation reads the boxes).
pub fn crop(scene: &Scene, frames: std::ops::Range<usize>) -> Scene {
    Scene {
        timestamps_us: scene.timestamps_us[frames.clone()].to_vec(),
        pedestrians: scene
            .pedestrians
            .iter()
            .map(|p| PedestrianTrack {
                id: p.id.clone(),
                poses: p.poses[frames.clone()].to_vec(),
            })
            .collect(),
        vehicles: scene
            .vehicles
            .iter()
            .map(|v| VehicleTrack {
                boxes: v.boxes[frames.clone()].to_vec(),
                ..v.clone()
            })
            .collect(),
        box_tracks: Vec::new(),
        ..scene.clone()
    }
}

/// Which samples of a split to draw.
#[derive(Debug, Clone, PartialEq)]
pub enum Pick {
    /// These split indices.
    Samples(Vec<usize>),
    /// The N samples where ours and the baseline differ most in JPE at the last horizon.
    MostDifferent(usize),
    /// The first N samples of the split (all when there are fewer).
    First(usize),
}

/// `[P]` pose tracks of `frames` frames from a flat `[P][frames][15][3]` buffer.
fn tracks(values: &[f32], persons: usize, frames: usize) -> Vec<PoseTrack> {
    values
        .chunks_exact(frames * POSE_VALUES)
        .take(persons)
        .map(|t| {
            t.chunks_exact(POSE_VALUES)
                .map(|pose| {
                    std::array::from_fn(|j| std::array::from_fn(|a| pose[3 * j + a] as f64))
                })
                .collect()
        })
        .collect()
}

/// The split indices of `pick` in `set`, checked against its length; `models` are ours and
/// the baseline's (`run` is ours, for messages).
fn pick_indices(
    pick: &Pick,
    (ours, base): (&VehPoseModel, Option<&VehPoseModel>),
    set: &SampleSet,
    split: Split,
    run: &Path,
    spec: &RunSpec,
    device: &Device,
) -> Result<Vec<usize>> {
    let (t_in, t_out) = (spec.model.t_in, spec.model.t_out);
    let indices: Vec<usize> = match pick {
        &Pick::MostDifferent(n) => {
            let Some(base) = base else {
                return Err(Error::config(
                    run,
                    "picking the samples where two runs differ most needs a baseline run",
                ));
            };
            let all: Vec<usize> = (0..set.len()).collect();
            let po = forecast_samples(ours, set, &all, 64, device)?;
            let pb = forecast_samples(base, set, &all, 64, device)?;
            let mut gain: Vec<(f64, usize)> = Vec::with_capacity(all.len());
            for chunk in all.chunks(256) {
                let w = SplitWindows::from_batch(&set.batch(chunk)?, t_in, t_out);
                let per = w.future.len() / chunk.len();
                for (s, &i) in chunk.iter().enumerate() {
                    let truth = &w.future[s * per..(s + 1) * per];
                    let d =
                        jpe_at(&pb[i], truth, t_out, t_out) - jpe_at(&po[i], truth, t_out, t_out);
                    gain.push((d.abs(), i));
                }
            }
            gain.sort_by(|a, b| b.0.total_cmp(&a.0));
            gain.iter().take(n.max(1)).map(|g| g.1).collect()
        }
        &Pick::First(n) => (0..n.clamp(1, set.len())).collect(),
        Pick::Samples(list) if list.is_empty() => vec![0],
        Pick::Samples(list) => list.clone(),
    };
    if let Some(&bad) = indices.iter().find(|&&i| i >= set.len()) {
        return Err(Error::input(
            set.dir(),
            format!("sample {bad}"),
            format!("out of range: the {split} split has {} samples", set.len()),
        ));
    }
    Ok(indices)
}

/// The scenes of Figure 5 for samples of the run `run`'s split: its forecasts ("ours", red)
/// and the `baseline` run's (blue) if given; with the split index of each.
pub fn forecast_scenes(
    run: &Path,
    baseline: Option<&Path>,
    split: Split,
    pick: &Pick,
    device: &Device,
) -> Result<(Vec<usize>, Vec<ForecastScene>)> {
    let spec = RunSpec::load(run)?;
    let ours = load_run_model(run, false, device)?;
    let base = baseline
        .map(|b| Ok::<_, Error>((RunSpec::load(b)?, load_run_model(b, false, device)?)))
        .transpose()?;
    let set = SampleSet::open(&spec.samples, spec.condition, split)?;
    if set.is_empty() {
        return Err(Error::input(
            set.dir(),
            format!("{split} split"),
            "no samples to draw",
        ));
    }
    let indices = pick_indices(
        pick,
        (&ours, base.as_ref().map(|b| &b.1)),
        &set,
        split,
        run,
        &spec,
        device,
    )?;
    let (t_in, t_out) = (spec.model.t_in, spec.model.t_out);
    let po = forecast_samples(&ours, &set, &indices, 64, device)?;
    let pb = base
        .as_ref()
        .map(|b| forecast_samples(&b.1, &set, &indices, 64, device))
        .transpose()?;
    let p = spec.condition.np;
    let t = t_in + t_out;
    let mut scenes = Vec::new();
    for (n, &i) in indices.iter().enumerate() {
        let data = set.get(i)?;
        let key = set.key(i)?;
        let (mut observed, mut future) = (Vec::new(), Vec::new());
        for track in data.poses.chunks_exact(t * POSE_VALUES) {
            let (o, f) = track.split_at(t_in * POSE_VALUES);
            observed.extend_from_slice(o);
            future.extend_from_slice(f);
        }
        let mut forecasts = Vec::new();
        if let (Some(pb), Some((base_spec, _))) = (&pb, &base) {
            let name = base_spec.model.variant.name().to_string();
            forecasts.push((name, BASELINE_COLOUR, tracks(&pb[n], p, t_out)));
        }
        forecasts.push((
            format!("{} (ours)", spec.model.variant.name()),
            OURS_COLOUR,
            tracks(&po[n], p, t_out),
        ));
        let vehicles = data
            .corners
            .chunks_exact(t * CORNER_VALUES)
            .map(|tr| {
                tr.chunks_exact(CORNER_VALUES)
                    .map(|c| std::array::from_fn(|k| std::array::from_fn(|a| c[3 * k + a] as f64)))
                    .collect()
            })
            .collect();
        scenes.push(ForecastScene {
            title: format!(
                "{split} sample {i}: scene {}, frames {}–{}, {}",
                key.scene,
                key.start,
                key.start + spec.protocol.scene_window() - 1,
                spec.condition
            ),
            observed: tracks(&observed, p, t_in),
            truth: tracks(&future, p, t_out),
            forecasts,
            vehicles,
            fps: spec.protocol.fps,
            horizons: spec.protocol.horizons.clone(),
            skeleton: spec.model.skeleton,
            risks: Vec::new(),
        });
    }
    Ok((indices, scenes))
}
