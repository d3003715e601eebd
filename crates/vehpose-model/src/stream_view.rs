//! The output of `vehpose stream` as the viewer and the figures show samples (issue 18):
//! each forecast group of a frame becomes a [`ForecastScene`] with the group's history and
//! true future taken from the replayed scene set, its vehicles, and the pedestrian–vehicle
//! risks of the frame (closest approach, when, where on the body, flagged or not).

use std::collections::HashMap;
use std::io::BufRead;
use std::path::Path;

use serde::{Deserialize, Serialize};
use vehpose_data::forecast::{ForecastScene, OURS_COLOUR, PairRisk};
use vehpose_data::format::SceneSet;
use vehpose_data::geometry::VehicleBox;
use vehpose_data::resample::{MAX_GAP_S, resample_track};
use vehpose_data::scene::{Scene, US_PER_S};

use crate::error::{Error, Result};
use crate::run::RunSpec;
use crate::stream::FrameForecast;

/// One line of `vehpose stream --out FILE.jsonl`: a frame of a replayed scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamLine {
    pub scene: String,
    #[serde(flatten)]
    pub forecast: FrameForecast,
    /// Time the forecaster took for the frame.
    pub latency_ms: f64,
}

/// Reads a `vehpose stream` output file; a line that is not a frame is an error naming it.
pub fn read_stream(path: &Path) -> Result<Vec<StreamLine>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut lines = Vec::new();
    for (n, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| Error::io(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        let parsed = serde_json::from_str(&line).map_err(|e| {
            Error::input(
                path,
                format!("line {}", n + 1),
                format!("not a frame of `vehpose stream` output ({e})"),
            )
        })?;
        lines.push(parsed);
    }
    Ok(lines)
}

/// Which stream samples to show.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamPick {
    /// The first N in the file's order (frame by frame, group by group).
    First(usize),
    /// These, by their index in the file's order.
    Samples(Vec<usize>),
    /// The N whose forecast comes closest to a vehicle.
    Riskiest(usize),
}

/// Vehicles shown per sample at most: the group's own K, then the nearest others at risk.
pub const MAX_SHOWN_VEHICLES: usize = 6;

/// One forecast group of a stream line, where the scene set holds its whole window.
struct Candidate<'a> {
    line: &'a StreamLine,
    group: usize,
    /// The least forecast distance of its pedestrians to any vehicle (∞ without vehicles).
    closest_m: f64,
}

/// The forecast scenes of the stream output `lines` (made by the run `spec` from the scene
/// set `set`), picked by `pick`, with their index among all stream samples; and the number of
/// groups left out because the scene set does not hold their whole window (history and
/// future), e.g. near a scene's end.
pub fn stream_scenes(
    lines: &[StreamLine],
    set: &SceneSet,
    spec: &RunSpec,
    pick: &StreamPick,
    source: &Path,
) -> Result<(Vec<usize>, Vec<ForecastScene>, usize)> {
    let ids: HashMap<&str, usize> = set.scene_ids().enumerate().map(|(i, s)| (s, i)).collect();
    let mut scenes: HashMap<&str, Scene> = HashMap::new();
    let mut all = Vec::new();
    let mut windows = Vec::new();
    let mut left_out = 0;
    for (n, line) in lines.iter().enumerate() {
        if !scenes.contains_key(line.scene.as_str()) {
            let &i = ids.get(line.scene.as_str()).ok_or_else(|| {
                Error::input(
                    source,
                    format!("frame {n} (scene {:?})", line.scene),
                    format!("the scene set {} has no such scene", set.dir().display()),
                )
            })?;
            scenes.insert(&line.scene, set.read_scene(i)?);
        }
        let scene = &scenes[line.scene.as_str()];
        for g in 0..line.forecast.groups.len() {
            match group_window(scene, line, g, spec) {
                Some(w) => {
                    let group = &line.forecast.groups[g];
                    let closest_m = line
                        .forecast
                        .risks
                        .iter()
                        .filter(|r| group.pedestrians.contains(&r.pedestrian))
                        .map(|r| r.distance_m)
                        .fold(f64::INFINITY, f64::min);
                    all.push(Candidate {
                        line,
                        group: g,
                        closest_m,
                    });
                    windows.push(Some(w));
                }
                None => left_out += 1,
            }
        }
    }
    if all.is_empty() {
        return Err(Error::input(
            source,
            "frames",
            format!(
                "no forecast group whose history and future the scene set {} holds",
                set.dir().display()
            ),
        ));
    }
    let indices: Vec<usize> = match pick {
        StreamPick::First(k) => (0..(*k).clamp(1, all.len())).collect(),
        StreamPick::Samples(list) => list.clone(),
        StreamPick::Riskiest(k) => {
            let mut order: Vec<usize> = (0..all.len()).collect();
            order.sort_by(|&a, &b| all[a].closest_m.total_cmp(&all[b].closest_m));
            order.truncate((*k).max(1));
            order
        }
    };
    if let Some(&bad) = indices.iter().find(|&&i| i >= all.len()) {
        return Err(Error::input(
            source,
            format!("sample {bad}"),
            format!("out of range: the stream has {} samples", all.len()),
        ));
    }
    let mut out = Vec::with_capacity(indices.len());
    for &i in &indices {
        let c = &all[i];
        let w = windows[i].take().expect("each sample is picked once");
        out.push(forecast_scene(c, w, spec));
    }
    Ok((indices, out, left_out))
}

/// A group's observed and true poses and the boxes of its shown vehicles over the window
/// (the run's rate), and those vehicles' ids.
struct GroupWindow {
    observed: Vec<Vec<vehpose_data::skeleton::Pose>>,
    truth: Vec<Vec<vehpose_data::skeleton::Pose>>,
    vehicles: Vec<(String, Vec<VehicleBox>)>,
}

/// The window of group `g` of `line` in `scene`, or `None` where a pedestrian's history or
/// future is not all there. Vehicles: the group's own, then the nearest others with a risk
/// (at most [`MAX_SHOWN_VEHICLES`]); a vehicle's missing frames repeat its nearest known box.
fn group_window(scene: &Scene, line: &StreamLine, g: usize, spec: &RunSpec) -> Option<GroupWindow> {
    let group = &line.forecast.groups[g];
    let (t_in, t_out, fps) = (spec.model.t_in, spec.model.t_out, spec.protocol.fps);
    let t0 = line.forecast.timestamp_us;
    let times: Vec<i64> = (0..t_in + t_out)
        .map(|k| t0 + ((k as f64 - (t_in as f64 - 1.0)) * US_PER_S / fps).round() as i64)
        .collect();
    let gap = (MAX_GAP_S * US_PER_S) as i64;
    let mut observed = Vec::new();
    let mut truth = Vec::new();
    for id in &group.pedestrians {
        let track = scene.pedestrians.iter().find(|p| &p.id == id)?;
        let poses = resample_track(&scene.timestamps_us, &track.poses, &times, gap);
        let poses: Vec<_> = poses.into_iter().collect::<Option<_>>()?;
        observed.push(poses[..t_in].to_vec());
        truth.push(poses[t_in..].to_vec());
    }
    let mut shown: Vec<String> = group.vehicles.clone();
    let mut at_risk: Vec<_> = line
        .forecast
        .risks
        .iter()
        .filter(|r| group.pedestrians.contains(&r.pedestrian) && !shown.contains(&r.vehicle))
        .collect();
    at_risk.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
    for r in at_risk {
        if shown.len() >= MAX_SHOWN_VEHICLES {
            break;
        }
        if !shown.contains(&r.vehicle) {
            shown.push(r.vehicle.clone());
        }
    }
    let vehicles = shown
        .into_iter()
        .filter_map(|id| {
            let track = scene.vehicles.iter().find(|v| v.id == id)?;
            let boxes = resample_track(&scene.timestamps_us, &track.boxes, &times, gap);
            Some((id, fill_nearest(boxes)?))
        })
        .collect();
    Some(GroupWindow {
        observed,
        truth,
        vehicles,
    })
}

/// Every entry, each missing one replaced by the nearest present one; `None` if none is.
fn fill_nearest<T: Copy>(values: Vec<Option<T>>) -> Option<Vec<T>> {
    let present: Vec<usize> = (0..values.len()).filter(|&i| values[i].is_some()).collect();
    if present.is_empty() {
        return None;
    }
    Some(
        (0..values.len())
            .map(|i| {
                let j = *present
                    .iter()
                    .min_by_key(|&&j| j.abs_diff(i))
                    .expect("one is present");
                values[j].expect("present")
            })
            .collect(),
    )
}

/// The forecast scene of a candidate and its window: the run's forecast in red, the risks of
/// its pedestrians against its shown vehicles.
fn forecast_scene(c: &Candidate<'_>, w: GroupWindow, spec: &RunSpec) -> ForecastScene {
    let line = c.line;
    let group = &line.forecast.groups[c.group];
    let vehicle_ids: Vec<&str> = w.vehicles.iter().map(|(id, _)| id.as_str()).collect();
    let risks: Vec<PairRisk> = line
        .forecast
        .risks
        .iter()
        .filter_map(|r| {
            Some(PairRisk {
                pedestrian: group.pedestrians.iter().position(|p| *p == r.pedestrian)?,
                vehicle: vehicle_ids.iter().position(|v| *v == r.vehicle)?,
                distance_m: r.distance_m,
                time_s: r.time_s,
                point: r.point,
                flagged: r.flagged,
            })
        })
        .collect();
    let closest = risks
        .iter()
        .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
    let closest = match closest {
        Some(r) => format!(
            "; closest: vehicle {} at {:.2} m in {:.1} s{}",
            vehicle_ids[r.vehicle],
            r.distance_m,
            r.time_s,
            if r.flagged { " (flagged)" } else { "" }
        ),
        None => String::new(),
    };
    ForecastScene {
        title: format!(
            "stream: scene {}, t = {:.2} s, pedestrian{} {}{closest}",
            line.scene,
            line.forecast.timestamp_us as f64 / US_PER_S,
            if group.pedestrians.len() == 1 {
                ""
            } else {
                "s"
            },
            group.pedestrians.join(", ")
        ),
        observed: w.observed,
        truth: w.truth,
        forecasts: vec![(
            format!("{} (stream)", spec.model.variant.name()),
            OURS_COLOUR,
            group.poses.clone(),
        )],
        vehicles: w
            .vehicles
            .into_iter()
            .map(|(_, boxes)| boxes.iter().map(VehicleBox::corners).collect())
            .collect(),
        fps: spec.protocol.fps,
        horizons: spec.protocol.horizons.clone(),
        skeleton: spec.model.skeleton,
        risks,
    }
}
