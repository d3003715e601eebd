//! A readable summary of a scene set (`vehpose inspect`): sizes, durations, rates, sources,
//! splits, track statistics, pose gaps and spatial extents — computed scene by scene so that
//! memory stays bounded by a few scenes.

use crate::error::Result;
use crate::format::SceneSet;
use crate::scene::Scene;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// Per-scene statistics of a track count.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackStats {
    /// Tracks over all scenes.
    pub total: usize,
    /// Fewest tracks in a scene (0 for an empty set).
    pub min: usize,
    /// Mean tracks per scene (0 for an empty set).
    pub mean: f64,
    /// Most tracks in a scene.
    pub max: usize,
}

impl TrackStats {
    fn of(counts: &[usize]) -> Self {
        let total = counts.iter().sum();
        TrackStats {
            total,
            min: counts.iter().copied().min().unwrap_or(0),
            mean: if counts.is_empty() {
                0.0
            } else {
                total as f64 / counts.len() as f64
            },
            max: counts.iter().copied().max().unwrap_or(0),
        }
    }
}

/// Axis-aligned bounds (metres, world frame) over all joints and box corners.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Extents {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Extents {
    fn empty() -> Self {
        Extents {
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        }
    }

    fn add(&mut self, p: [f64; 3]) {
        for ((lo, hi), v) in self.min.iter_mut().zip(&mut self.max).zip(p) {
            *lo = lo.min(v);
            *hi = hi.max(v);
        }
    }

    fn merge(&mut self, o: &Extents) {
        self.add(o.min);
        self.add(o.max);
    }

    fn is_empty(&self) -> bool {
        self.min[0] > self.max[0]
    }
}

/// How many scenes have a frame rate (rounded to 0.01 Hz).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateCount {
    pub hz: f64,
    pub scenes: usize,
}

/// Summary of a scene set; `Display` prints a report, `Serialize` gives `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The set's folder.
    pub path: String,
    pub scenes: usize,
    /// Sum of the scenes' durations (first to last frame), seconds.
    pub total_duration_s: f64,
    /// Mean scene duration, seconds.
    pub mean_duration_s: f64,
    /// The joint layout of the poses.
    pub skeleton: crate::skeleton::Skeleton,
    /// The manifest's nominal rate (`None` when scenes differ).
    pub nominal_frame_rate_hz: Option<f64>,
    /// Scenes per frame rate, rounded to 0.01 Hz, ascending.
    pub frame_rates_hz: Vec<RateCount>,
    /// Scenes with fewer than two frames (no rate).
    pub scenes_without_rate: usize,
    /// Time-base frames over all scenes.
    pub frames: usize,
    /// Scenes per source.
    pub sources: BTreeMap<String, usize>,
    /// Scenes per split (`none` for unassigned).
    pub splits: BTreeMap<String, usize>,
    pub pedestrian_tracks: TrackStats,
    pub vehicle_tracks: TrackStats,
    /// Present (pedestrian, frame) poses.
    pub pedestrian_frames: usize,
    /// Gaps: (pedestrian, frame) slots between a track's first and last present frame where
    /// the pose is absent ("frames with missing joints").
    pub pedestrian_gap_frames: usize,
    /// Present (vehicle, frame) boxes.
    pub vehicle_box_frames: usize,
    /// Box-only tracks (road users without a skeleton) per category (`pedestrian`,
    /// `cyclist`, `none` without one).
    pub box_tracks: BTreeMap<String, usize>,
    /// Present (box-only track, frame) boxes.
    pub box_track_frames: usize,
    /// Interaction events per kind (synthetic scenes; imported ones have none).
    pub events: BTreeMap<String, usize>,
    /// Scenes with vehicle effects (counterfactual replays), and their non-zero entries
    /// (pedestrian, frame) and those of at least 0.25 m at the last horizon.
    pub effect_scenes: usize,
    pub effect_entries: usize,
    pub effect_entries_025: usize,
    /// Bounds over all joints and box corners; `None` when nothing is present.
    pub extents: Option<Extents>,
    /// The set's content hash.
    pub content_hash: String,
}

/// What one scene contributes.
struct SceneStats {
    duration_s: f64,
    rate: Option<f64>,
    frames: usize,
    pedestrians: usize,
    vehicles: usize,
    ped_frames: usize,
    gaps: usize,
    box_frames: usize,
    box_tracks: BTreeMap<String, usize>,
    box_track_frames: usize,
    events: BTreeMap<String, usize>,
    effects: Option<(usize, usize)>,
    extents: Extents,
}

impl SceneStats {
    fn of(s: &Scene) -> Self {
        let mut extents = Extents::empty();
        let mut ped_frames = 0;
        let mut gaps = 0;
        for t in &s.pedestrians {
            let first = t.poses.iter().position(Option::is_some);
            let last = t.poses.iter().rposition(Option::is_some);
            if let (Some(a), Some(b)) = (first, last) {
                gaps += t.poses[a..=b].iter().filter(|p| p.is_none()).count();
            }
            for pose in t.poses.iter().flatten() {
                ped_frames += 1;
                for &j in pose {
                    extents.add(j);
                }
            }
        }
        let mut box_frames = 0;
        for t in &s.vehicles {
            for b in t.boxes.iter().flatten() {
                box_frames += 1;
                for c in b.corners() {
                    extents.add(c);
                }
            }
        }
        let mut box_tracks = BTreeMap::new();
        let mut box_track_frames = 0;
        for t in &s.box_tracks {
            let cat = t.category.clone().unwrap_or_else(|| "none".into());
            *box_tracks.entry(cat).or_default() += 1;
            for b in t.boxes.iter().flatten() {
                box_track_frames += 1;
                for c in b.corners() {
                    extents.add(c);
                }
            }
        }
        let mut events = BTreeMap::new();
        for e in &s.interactions.events {
            *events.entry(e.kind.name().to_string()).or_default() += 1;
        }
        let effects = s.interactions.effects.as_ref().map(|fx| {
            let big = fx.entries.iter().filter(|e| e.last_m() >= 0.25).count();
            (fx.entries.len(), big)
        });
        SceneStats {
            events,
            effects,
            duration_s: s.duration_s(),
            rate: s.frame_rate_hz(),
            frames: s.num_frames(),
            pedestrians: s.pedestrians.len(),
            vehicles: s.vehicles.len(),
            ped_frames,
            gaps,
            box_frames,
            box_tracks,
            box_track_frames,
            extents,
        }
    }
}

/// Summarises `set`, reading it scene by scene (a few scenes in parallel).
pub fn summarize(set: &SceneSet) -> Result<Summary> {
    let stats: Vec<SceneStats> = (0..set.len())
        .into_par_iter()
        .map(|i| set.read_scene(i).map(|s| SceneStats::of(&s)))
        .collect::<Result<_>>()?;
    let m = set.manifest();
    let n = stats.len();
    let total_duration_s: f64 = stats.iter().map(|s| s.duration_s).sum();
    let mut rates: BTreeMap<i64, usize> = BTreeMap::new();
    for r in stats.iter().filter_map(|s| s.rate) {
        *rates.entry((r * 100.0).round() as i64).or_default() += 1;
    }
    let mut sources = BTreeMap::new();
    let mut splits = BTreeMap::new();
    for e in &m.scenes {
        *sources.entry(e.source.clone()).or_default() += 1;
        let split = e.split.map_or("none", |s| s.as_str());
        *splits.entry(split.to_string()).or_default() += 1;
    }
    let mut extents = Extents::empty();
    for s in &stats {
        if !s.extents.is_empty() {
            extents.merge(&s.extents);
        }
    }
    let mut box_tracks = BTreeMap::new();
    for s in &stats {
        for (k, v) in &s.box_tracks {
            *box_tracks.entry(k.clone()).or_default() += v;
        }
    }
    let peds: Vec<usize> = stats.iter().map(|s| s.pedestrians).collect();
    let vehs: Vec<usize> = stats.iter().map(|s| s.vehicles).collect();
    Ok(Summary {
        path: set.dir().display().to_string(),
        scenes: n,
        total_duration_s,
        mean_duration_s: if n == 0 {
            0.0
        } else {
            total_duration_s / n as f64
        },
        skeleton: m.skeleton,
        nominal_frame_rate_hz: m.frame_rate_hz,
        frame_rates_hz: rates
            .into_iter()
            .map(|(k, scenes)| RateCount {
                hz: k as f64 / 100.0,
                scenes,
            })
            .collect(),
        scenes_without_rate: stats.iter().filter(|s| s.rate.is_none()).count(),
        frames: stats.iter().map(|s| s.frames).sum(),
        sources,
        splits,
        pedestrian_tracks: TrackStats::of(&peds),
        vehicle_tracks: TrackStats::of(&vehs),
        pedestrian_frames: stats.iter().map(|s| s.ped_frames).sum(),
        pedestrian_gap_frames: stats.iter().map(|s| s.gaps).sum(),
        vehicle_box_frames: stats.iter().map(|s| s.box_frames).sum(),
        box_tracks,
        box_track_frames: stats.iter().map(|s| s.box_track_frames).sum(),
        events: stats.iter().fold(BTreeMap::new(), |mut m, s| {
            for (k, v) in &s.events {
                *m.entry(k.clone()).or_default() += v;
            }
            m
        }),
        effect_scenes: stats.iter().filter(|s| s.effects.is_some()).count(),
        effect_entries: stats.iter().filter_map(|s| s.effects).map(|e| e.0).sum(),
        effect_entries_025: stats.iter().filter_map(|s| s.effects).map(|e| e.1).sum(),
        extents: (!extents.is_empty()).then_some(extents),
        content_hash: m.content_hash.clone(),
    })
}

fn counts(map: &BTreeMap<String, usize>) -> String {
    if map.is_empty() {
        return "-".into();
    }
    map.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scene set {}", self.path)?;
        writeln!(f, "  scenes:             {}", self.scenes)?;
        writeln!(
            f,
            "  duration:           {:.1} s in total, {:.2} s per scene on average",
            self.total_duration_s, self.mean_duration_s
        )?;
        writeln!(
            f,
            "  skeleton:           {} ({})",
            self.skeleton,
            self.skeleton.description()
        )?;
        let rates = if self.frame_rates_hz.is_empty() {
            "-".to_string()
        } else {
            self.frame_rates_hz
                .iter()
                .map(|r| format!("{} Hz ({} scene{})", r.hz, r.scenes, plural(r.scenes)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        write!(f, "  frame rate:         ")?;
        match self.nominal_frame_rate_hz {
            Some(hz) => write!(f, "nominal {hz} Hz; per scene {rates}")?,
            None => write!(f, "scenes differ; per scene {rates}")?,
        }
        if self.scenes_without_rate > 0 {
            write!(
                f,
                "; {} scene(s) with fewer than 2 frames",
                self.scenes_without_rate
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "  frames:             {} (time-base frames over all scenes)",
            self.frames
        )?;
        writeln!(f, "  sources:            {}", counts(&self.sources))?;
        writeln!(f, "  splits:             {}", counts(&self.splits))?;
        for (name, t) in [
            ("pedestrian", &self.pedestrian_tracks),
            ("vehicle", &self.vehicle_tracks),
        ] {
            writeln!(
                f,
                "  {name} tracks:{:pad$}{} (per scene min {} / mean {:.2} / max {})",
                "",
                t.total,
                t.min,
                t.mean,
                t.max,
                pad = 20 - name.len() - 8
            )?;
        }
        writeln!(
            f,
            "  pedestrian frames:  {} present poses",
            self.pedestrian_frames
        )?;
        writeln!(
            f,
            "  missing joints:     {} (pedestrian, frame) gaps: absent poses between a track's \
             first and last present frame",
            self.pedestrian_gap_frames
        )?;
        writeln!(
            f,
            "  vehicle box frames: {} present boxes",
            self.vehicle_box_frames
        )?;
        if !self.box_tracks.is_empty() {
            let total: usize = self.box_tracks.values().sum();
            writeln!(
                f,
                "  box-only tracks:    {total} ({}; boxes without a skeleton, {} present \
                 boxes; `vehpose lift` gives the pedestrians a body)",
                counts(&self.box_tracks),
                self.box_track_frames
            )?;
        }
        if !self.events.is_empty() {
            writeln!(
                f,
                "  interaction events: {} ({})",
                self.events.values().sum::<usize>(),
                counts(&self.events)
            )?;
        }
        if self.effect_scenes > 0 {
            writeln!(
                f,
                "  vehicle effects:    {} scene(s) replayed without vehicles: {} (pedestrian, \
                 frame) with an effect, {} of ≥ 0.25 m at the last horizon",
                self.effect_scenes, self.effect_entries, self.effect_entries_025
            )?;
        } else {
            writeln!(
                f,
                "  vehicle effects:    none (only synthetic scenes know what the pedestrians \
                 would have done without the vehicles)"
            )?;
        }
        match &self.extents {
            Some(e) => writeln!(
                f,
                "  extents (m):        x [{}, {}]  y [{}, {}]  z [{}, {}] \
                 (all joints and box corners)",
                num(e.min[0]),
                num(e.max[0]),
                num(e.min[1]),
                num(e.max[1]),
                num(e.min[2]),
                num(e.max[2])
            )?,
            None => writeln!(f, "  extents (m):        - (nothing present)")?,
        }
        writeln!(f, "  content hash:       {}", self.content_hash)
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// A coordinate for the report: millimetre precision, scientific notation when huge or tiny.
fn num(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:.3e}")
    } else {
        format!("{v:.3}")
    }
}
