//! The scene model (SPEC §1): a time base, pedestrian tracks with 15-joint poses, vehicle
//! tracks with 3D boxes, each with per-frame presence; world frame z up, metres.

use crate::geometry::VehicleBox;
use crate::skeleton::{Pose, ROOT};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Microseconds per second: timestamps are integer microseconds (Waymo's unit), so a
/// round trip through the files is exact.
pub const US_PER_S: f64 = 1e6;

/// Which split a scene belongs to (assigned by scene, never by window).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Validation,
    Test,
}

impl Split {
    /// The lowercase name used in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
        }
    }

    /// Parses the lowercase name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "train" => Some(Split::Train),
            "validation" | "val" => Some(Split::Validation),
            "test" => Some(Split::Test),
            _ => None,
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A pedestrian: a stable id and one optional pose per scene frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PedestrianTrack {
    pub id: String,
    /// `poses[f]` is the pose at the scene's frame `f`, `None` where the pedestrian is absent.
    pub poses: Vec<Option<Pose>>,
}

/// A vehicle: a stable id, an optional category from the source, one optional box per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleTrack {
    pub id: String,
    /// Source category (e.g. `"car"`, `"BUS"`); informational.
    pub category: Option<String>,
    /// `boxes[f]` is the box at the scene's frame `f`, `None` where the vehicle is absent.
    pub boxes: Vec<Option<VehicleBox>>,
}

/// Category of a [`BoxTrack`] that is a pedestrian (the only one [`crate::lift`] gives a
/// body).
pub const BOX_PEDESTRIAN: &str = "pedestrian";
/// Category of a [`BoxTrack`] that is a cyclist (kept for counts and context; no body).
pub const BOX_CYCLIST: &str = "cyclist";

/// A road user known only by its 3D box, without a skeleton: the pedestrians and cyclists
/// of a real driving log (Waymo, Argoverse 2), before [`crate::lift`] gives the pedestrians
/// a body. Segmentation ignores these tracks (it needs skeletons); `inspect` counts them.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxTrack {
    pub id: String,
    /// [`BOX_PEDESTRIAN`] or [`BOX_CYCLIST`] for what the importers write; any text from a
    /// user's files.
    pub category: Option<String>,
    /// `boxes[f]` is the box at the scene's frame `f`, `None` where the agent is absent.
    pub boxes: Vec<Option<VehicleBox>>,
}

impl BoxTrack {
    /// Whether the track is a pedestrian ([`BOX_PEDESTRIAN`]).
    pub fn is_pedestrian(&self) -> bool {
        self.category.as_deref() == Some(BOX_PEDESTRIAN)
    }
}

/// A scene reduced to what segmentation needs: each pedestrian's root (pelvis) trajectory
/// and the vehicle tracks, on the scene's time base (see `Scene::roots`,
/// `SceneSet::read_scene_roots`).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneRoots {
    pub id: String,
    pub split: Option<Split>,
    pub timestamps_us: Vec<i64>,
    /// (pedestrian id, root position per frame or `None` where absent).
    pub pedestrians: Vec<(String, Vec<Option<[f64; 3]>>)>,
    pub vehicles: Vec<VehicleTrack>,
}

impl SceneRoots {
    /// Number of frames of the time base.
    pub fn num_frames(&self) -> usize {
        self.timestamps_us.len()
    }
}

/// A scene: one recording (or one synthetic episode) on a single time base.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Unique id of the scene in its set (e.g. a Waymo segment name).
    pub id: String,
    /// Where it came from (`synthetic`, `waymo-v2`, `waymo-3dskelmo`, `womd`, `av2`, ...).
    pub source: String,
    /// The split the scene is assigned to, if any.
    pub split: Option<Split>,
    /// Frame timestamps in microseconds, strictly increasing.
    pub timestamps_us: Vec<i64>,
    pub pedestrians: Vec<PedestrianTrack>,
    pub vehicles: Vec<VehicleTrack>,
    /// Road users with boxes but no skeleton (see [`BoxTrack`]); empty for synthetic scenes
    /// and for sets written before this table existed.
    pub box_tracks: Vec<BoxTrack>,
    /// What the scene's maker knows of the vehicles' part in the pedestrians' motion
    /// (synthetic scenes: events and counterfactual vehicle effects; empty elsewhere).
    pub interactions: crate::interactions::Interactions,
}

/// What is wrong with a scene that violates the model's invariants.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneDefect {
    /// Timestamps are not strictly increasing at this frame.
    NonMonotonicTime { frame: usize },
    /// A track's frame count differs from the time base.
    TrackLength {
        agent: String,
        len: usize,
        frames: usize,
    },
    /// A value is NaN or infinite.
    NonFinite { agent: String, frame: usize },
    /// Two tracks of one kind share an id.
    DuplicateId { agent: String },
}

impl fmt::Display for SceneDefect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SceneDefect::NonMonotonicTime { frame } => {
                write!(f, "timestamps are not strictly increasing at frame {frame}")
            }
            SceneDefect::TrackLength { agent, len, frames } => write!(
                f,
                "track {agent:?} has {len} frames but the time base has {frames}"
            ),
            SceneDefect::NonFinite { agent, frame } => {
                write!(
                    f,
                    "agent {agent:?} has a NaN or infinite value at frame {frame}"
                )
            }
            SceneDefect::DuplicateId { agent } => write!(f, "agent id {agent:?} appears twice"),
        }
    }
}

impl Scene {
    /// Number of frames of the time base.
    pub fn num_frames(&self) -> usize {
        self.timestamps_us.len()
    }

    /// Mean root (pelvis) position of `pedestrians` (track indices, each present) at
    /// `frame`: the normalising origin of a sample (SPEC §4).
    pub fn mean_root(&self, pedestrians: &[usize], frame: usize) -> [f64; 3] {
        let mut m = [0.0; 3];
        for &p in pedestrians {
            let r = self.pedestrians[p].poses[frame].expect("pedestrian present")[ROOT];
            for a in 0..3 {
                m[a] += r[a] / pedestrians.len() as f64;
            }
        }
        m
    }

    /// Ids of the pedestrian tracks at `indices`.
    pub fn pedestrian_ids(&self, indices: &[usize]) -> Vec<String> {
        indices
            .iter()
            .map(|&p| self.pedestrians[p].id.clone())
            .collect()
    }

    /// Ids of the vehicle tracks at `indices`.
    pub fn vehicle_ids(&self, indices: &[usize]) -> Vec<String> {
        indices
            .iter()
            .map(|&v| self.vehicles[v].id.clone())
            .collect()
    }

    /// The root trajectories and vehicle tracks of the scene.
    pub fn roots(&self) -> SceneRoots {
        SceneRoots {
            id: self.id.clone(),
            split: self.split,
            timestamps_us: self.timestamps_us.clone(),
            pedestrians: self
                .pedestrians
                .iter()
                .map(|t| {
                    let roots = t.poses.iter().map(|p| p.map(|p| p[ROOT])).collect();
                    (t.id.clone(), roots)
                })
                .collect(),
            vehicles: self.vehicles.clone(),
        }
    }

    /// Duration from first to last frame, in seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.timestamps_us.first(), self.timestamps_us.last()) {
            (Some(a), Some(b)) => (b - a) as f64 / US_PER_S,
            _ => 0.0,
        }
    }

    /// Mean frame rate in Hz from the time base (`None` with fewer than two frames).
    pub fn frame_rate_hz(&self) -> Option<f64> {
        let n = self.timestamps_us.len();
        (n >= 2 && self.duration_s() > 0.0).then(|| (n - 1) as f64 / self.duration_s())
    }

    /// Root (pelvis) position of pedestrian `p` at frame `f`, if present.
    pub fn root(&self, p: usize, f: usize) -> Option<[f64; 3]> {
        self.pedestrians[p].poses[f].map(|pose| pose[ROOT])
    }

    /// Checks the invariants every reader and generator must guarantee.
    pub fn validate(&self) -> Result<(), SceneDefect> {
        let n = self.num_frames();
        if let Some(f) = (1..n).find(|&f| self.timestamps_us[f] <= self.timestamps_us[f - 1]) {
            return Err(SceneDefect::NonMonotonicTime { frame: f });
        }
        let mut seen = std::collections::HashSet::new();
        for t in &self.pedestrians {
            if !seen.insert(&t.id) {
                return Err(SceneDefect::DuplicateId {
                    agent: t.id.clone(),
                });
            }
            if t.poses.len() != n {
                return Err(SceneDefect::TrackLength {
                    agent: t.id.clone(),
                    len: t.poses.len(),
                    frames: n,
                });
            }
            for (f, p) in t.poses.iter().enumerate() {
                if let Some(p) = p
                    && !p.iter().flatten().all(|v| v.is_finite())
                {
                    return Err(SceneDefect::NonFinite {
                        agent: t.id.clone(),
                        frame: f,
                    });
                }
            }
        }
        let vehicles = self.vehicles.iter().map(|t| (&t.id, &t.boxes));
        check_box_tracks(vehicles, n)?;
        check_box_tracks(self.box_tracks.iter().map(|t| (&t.id, &t.boxes)), n)
    }
}

/// Unique ids, one box slot per frame and valid boxes, for one kind of box track.
fn check_box_tracks<'a>(
    tracks: impl Iterator<Item = (&'a String, &'a Vec<Option<VehicleBox>>)>,
    n: usize,
) -> Result<(), SceneDefect> {
    let mut seen = std::collections::HashSet::new();
    for (id, boxes) in tracks {
        if !seen.insert(id) {
            return Err(SceneDefect::DuplicateId { agent: id.clone() });
        }
        if boxes.len() != n {
            return Err(SceneDefect::TrackLength {
                agent: id.clone(),
                len: boxes.len(),
                frames: n,
            });
        }
        for (f, b) in boxes.iter().enumerate() {
            if let Some(b) = b
                && !b.is_valid()
            {
                return Err(SceneDefect::NonFinite {
                    agent: id.clone(),
                    frame: f,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene {
            id: "s".into(),
            source: "test".into(),
            split: None,
            timestamps_us: vec![0, 100_000, 200_000],
            pedestrians: vec![PedestrianTrack {
                id: "p".into(),
                poses: vec![Some([[0.0; 3]; 15]), None, Some([[1.0; 3]; 15])],
            }],
            vehicles: vec![],
            box_tracks: vec![],
            interactions: Default::default(),
        }
    }

    #[test]
    fn validate_accepts_good_and_names_defects() {
        let s = scene();
        assert_eq!(s.validate(), Ok(()));
        assert!((s.frame_rate_hz().unwrap() - 10.0).abs() < 1e-12);
        let mut bad = s.clone();
        bad.timestamps_us[2] = 100_000;
        assert_eq!(
            bad.validate(),
            Err(SceneDefect::NonMonotonicTime { frame: 2 })
        );
        let mut bad = s.clone();
        bad.pedestrians[0].poses[0].as_mut().unwrap()[3][1] = f64::NAN;
        assert!(matches!(
            bad.validate(),
            Err(SceneDefect::NonFinite { frame: 0, .. })
        ));
        let mut bad = s;
        bad.pedestrians[0].poses.pop();
        assert!(matches!(
            bad.validate(),
            Err(SceneDefect::TrackLength { .. })
        ));
    }
}
