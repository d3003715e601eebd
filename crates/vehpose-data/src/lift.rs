//! Real bodies on real tracks (`vehpose lift`): every box-only pedestrian of a driving log
//! ([`BoxTrack`] with category `pedestrian`) gets a motion-capture body whose root follows
//! the real track — position, heading and speed — so the result is a pose-forecasting scene
//! with real pedestrian trajectories and the real vehicles around them.
//!
//! # Method
//!
//! 1. *Motion library* ([`MotionLibrary::build`]): 15-joint poses from BVH files (z up,
//!    metres). The ground of each file is the 5th percentile of its lower ankle's height
//!    minus [`ANKLE_HEIGHT_M`]. *Gait cycles*: the root's horizontal velocity is smoothed
//!    over ±0.25 s; a cycle runs between two consecutive instants at which the left ankle
//!    passes the right one going forward (the sign change of (left − right ankle) · walking
//!    direction; crossings within 0.3 s of the previous one are ignored); it is kept when it lasts 0.6–1.8 s, moves the root at 0.4–2.5 m/s and is
//!    straight (net displacement ≥ 0.9 × path length). *Standing clips*: runs of at least
//!    0.5 s during which the smoothed root speed stays below 0.15 m/s. Each clip is stored
//!    in a body frame: the root's horizontal position (a cycle: its straight-line
//!    progression from start to end, so sway and pelvis bob stay) is subtracted, and the
//!    pose rotated so that the walking direction (a standing clip: the facing direction,
//!    perpendicular to the hip line) is +x. The library's body height is the median head-top
//!    height above the ground over all clips.
//! 2. *Track motion*: the box centres of each run of consecutive present frames give the
//!    velocity (central differences, then a 5-frame moving average). The pedestrian walks
//!    while the speed is above 0.4 m/s and stands once it drops below 0.25 m/s (hysteresis);
//!    a run of one or two frames stands.
//! 3. *Body*: scaled by (median box height) / (library body height), constant for the
//!    track. *Walking*: the gait cycle whose scaled speed is nearest (in ratio) to the
//!    track's mean walking speed (over all its runs, so one track keeps one body across its
//!    gaps) is played with its phase advanced by speed / scaled stride length,
//!    so the feet's cadence follows the real speed frame by frame (the time warp); the body
//!    faces the direction of motion. *Standing*: the standing clip is played back and forth
//!    (no jump at its ends), facing the box heading; it is taken from the same capture as
//!    the cycle when that has one (the same body), else the longest. Walking and standing poses are blended
//!    linearly over 0.4 s in the body frame, then every bone is set back to the cycle's
//!    length along its blended direction (parents first), so a track's bone lengths are
//!    exactly constant; the heading turns at most 360°/s.
//! 4. *Placement*: body frame → world by the heading, the root's horizontal position is the
//!    box centre plus the clip's own sway, heights are above the box's bottom face.
//!
//! # Limits
//!
//! Only walking and standing (no running, sitting, looking around, gestures); turning
//! rotates the whole body (no turning steps), and sharp turns slide the feet; foot contacts
//! are not enforced (some foot sliding where the real speed changes quickly); the stride
//! length is the clip's (scaled), so a very fast or slow real walker plays the clip at a
//! cadence outside the natural range; the pose at a cycle's end and start differ slightly
//! (a small jump at each cycle boundary); bodies do not avoid each other or the vehicles;
//! the real tracks' box noise is smoothed but not removed; the walk–stand blend is a linear
//! blend of joint positions with bone lengths restored, not a blend of joint rotations, and
//! a standing clip of another capture (another body, its bones set to the cycle's) is used
//! when the cycle's capture has none. The poses are plausible real
//! human motion, not the pedestrians' true poses: use them to test pipelines and models on
//! real trajectories and traffic, not as ground truth of body motion.

use crate::error::{Error, Result};
use crate::geometry::{VehicleBox, wrap_angle};
use crate::import::bvh::{self, BvhOptions};
use crate::scene::{PedestrianTrack, Scene, US_PER_S};
use crate::skeleton::{BONES, NUM_JOINTS, Pose, bone_lengths};
use std::f64::consts::PI;
use std::path::PathBuf;

/// Height of the ankle joint above the ground, metres (for the mocap ground estimate).
pub const ANKLE_HEIGHT_M: f64 = 0.08;

const L_HIP: usize = 1;
const L_ANKLE: usize = 3;
const R_HIP: usize = 4;
const R_ANKLE: usize = 6;
const HEAD_TOP: usize = 8;

/// A clip in the body frame: poses with the root's progression removed, +x forward, z above
/// the ground, at `fps`.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    /// The file it comes from and its first frame there.
    pub source: String,
    pub start_frame: usize,
    pub poses: Vec<Pose>,
    pub fps: f64,
    /// Gait cycles: the root's travel over the clip (m), 0 for standing clips.
    pub stride_m: f64,
}

impl Clip {
    /// Duration in seconds (frames − 1 steps for a cycle, as its last frame is the next
    /// cycle's first).
    pub fn duration_s(&self) -> f64 {
        (self.poses.len() - 1) as f64 / self.fps
    }

    /// Walking speed of a cycle, m/s.
    pub fn speed(&self) -> f64 {
        self.stride_m / self.duration_s()
    }

    /// The pose at fractional frame `x` (clamped), interpolated linearly.
    fn at(&self, x: f64) -> Pose {
        let n = self.poses.len();
        let x = x.clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 2);
        let w = x - i as f64;
        lerp_pose(&self.poses[i], &self.poses[i + 1], w)
    }
}

/// `p` with each bone (parent first, as [`BONES`] is ordered) set to length `lens[k]` along
/// its own direction; the root stays.
fn with_bone_lengths(p: &Pose, lens: &[f64; NUM_JOINTS - 1]) -> Pose {
    let mut out = *p;
    for (k, &(a, b)) in BONES.iter().enumerate() {
        let d = [p[b][0] - p[a][0], p[b][1] - p[a][1], p[b][2] - p[a][2]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if n > 1e-12 {
            out[b] = std::array::from_fn(|i| out[a][i] + d[i] / n * lens[k]);
        }
    }
    out
}

fn lerp_pose(a: &Pose, b: &Pose, w: f64) -> Pose {
    std::array::from_fn(|j| std::array::from_fn(|k| a[j][k] + (b[j][k] - a[j][k]) * w))
}

/// Gait cycles and standing clips from motion capture (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionLibrary {
    pub cycles: Vec<Clip>,
    pub standing: Vec<Clip>,
    /// Median head-top height above the ground over all clips, m.
    pub body_height_m: f64,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Smoothed horizontal root velocity at each frame (central difference over ±`half`).
fn root_velocity(poses: &[Pose], fps: f64, half: usize) -> Vec<[f64; 2]> {
    let n = poses.len();
    (0..n)
        .map(|f| {
            let a = f.saturating_sub(half);
            let b = (f + half).min(n - 1);
            if b == a {
                return [0.0, 0.0];
            }
            let dt = (b - a) as f64 / fps;
            [
                (poses[b][0][0] - poses[a][0][0]) / dt,
                (poses[b][0][1] - poses[a][0][1]) / dt,
            ]
        })
        .collect()
}

/// The pose relative to `origin` (horizontal), rotated by −`yaw`, heights above `ground`.
fn to_body(p: &Pose, origin: [f64; 2], yaw: f64, ground: f64) -> Pose {
    let (s, c) = (-yaw).sin_cos();
    std::array::from_fn(|j| {
        let (x, y) = (p[j][0] - origin[0], p[j][1] - origin[1]);
        [c * x - s * y, s * x + c * y, p[j][2] - ground]
    })
}

/// Facing direction from the hip line (left hip − right hip, rotated by −90°).
fn facing(p: &Pose) -> f64 {
    let (dx, dy) = (p[L_HIP][0] - p[R_HIP][0], p[L_HIP][1] - p[R_HIP][1]);
    (-dx).atan2(dy)
}

/// One motion capture file's poses with their ground and smoothed root motion, from which
/// the library's clips are cut.
struct Capture {
    /// The file, for the clips' `source`.
    name: String,
    poses: Vec<Pose>,
    fps: f64,
    /// The 5th percentile of the lower ankle's height minus [`ANKLE_HEIGHT_M`].
    ground: f64,
    /// The root's horizontal velocity smoothed over ±0.25 s, and its speed.
    vel: Vec<[f64; 2]>,
    speed: Vec<f64>,
}

impl Capture {
    /// The ground and smoothed root motion of `poses` (at least two) at `fps`.
    fn new(name: String, poses: Vec<Pose>, fps: f64) -> Self {
        let mut lows: Vec<f64> = poses
            .iter()
            .map(|p| p[L_ANKLE][2].min(p[R_ANKLE][2]))
            .collect();
        let ground = percentile(&mut lows, 0.05) - ANKLE_HEIGHT_M;
        let half = ((0.25 * fps).round() as usize).max(1);
        let vel = root_velocity(&poses, fps, half);
        let speed: Vec<f64> = vel.iter().map(|v| v[0].hypot(v[1])).collect();
        Capture {
            name,
            poses,
            fps,
            ground,
            vel,
            speed,
        }
    }

    /// The frames at which the left ankle passes the right one going forward (while the
    /// root moves faster than 0.3 m/s); crossings closer than 0.3 s to the previous one are
    /// noise near zero.
    fn ankle_crossings(&self) -> Vec<usize> {
        let fwd_diff = |f: usize| {
            let v = self.vel[f];
            let s = self.speed[f].max(1e-9);
            let p = &self.poses[f];
            ((p[L_ANKLE][0] - p[R_ANKLE][0]) * v[0] + (p[L_ANKLE][1] - p[R_ANKLE][1]) * v[1]) / s
        };
        let debounce = (0.3 * self.fps).round() as usize;
        let mut crossings: Vec<usize> = Vec::new();
        for (f, &sp) in self.speed.iter().enumerate().skip(1) {
            if sp > 0.3
                && fwd_diff(f - 1) <= 0.0
                && fwd_diff(f) > 0.0
                && crossings.last().is_none_or(|&c| f - c >= debounce)
            {
                crossings.push(f);
            }
        }
        crossings
    }

    /// Gait cycles between consecutive forward ankle crossings that last 0.6–1.8 s, move at
    /// 0.4–2.5 m/s and are straight, in the body frame of their straight-line progression.
    fn gait_cycles(&self) -> Vec<Clip> {
        let poses = &self.poses;
        let fps = self.fps;
        let mut cycles = Vec::new();
        for w in self.ankle_crossings().windows(2) {
            let (a, b) = (w[0], w[1]);
            let dur = (b - a) as f64 / fps;
            let (ra, rb) = (poses[a][0], poses[b][0]);
            let net = (rb[0] - ra[0]).hypot(rb[1] - ra[1]);
            let path_len: f64 = (a..b)
                .map(|f| {
                    (poses[f + 1][0][0] - poses[f][0][0]).hypot(poses[f + 1][0][1] - poses[f][0][1])
                })
                .sum();
            let v = net / dur;
            if !(0.6..=1.8).contains(&dur) || !(0.4..=2.5).contains(&v) || net < 0.9 * path_len {
                continue;
            }
            let yaw = (rb[1] - ra[1]).atan2(rb[0] - ra[0]);
            let clip: Vec<Pose> = (a..=b)
                .map(|f| {
                    let u = (f - a) as f64 / (b - a) as f64;
                    let o = [ra[0] + (rb[0] - ra[0]) * u, ra[1] + (rb[1] - ra[1]) * u];
                    to_body(&poses[f], o, yaw, self.ground)
                })
                .collect();
            cycles.push(Clip {
                source: self.name.clone(),
                start_frame: a,
                poses: clip,
                fps,
                stride_m: net,
            });
        }
        cycles
    }

    /// Standing clips: runs of at least 0.5 s below 0.15 m/s, in the body frame of their
    /// middle frame (root over the origin, facing +x).
    fn standing_clips(&self) -> Vec<Clip> {
        let (poses, speed) = (&self.poses, &self.speed);
        let min_len = (0.5 * self.fps).round() as usize;
        let mut standing = Vec::new();
        let mut f = 0;
        while f < poses.len() {
            if speed[f] >= 0.15 {
                f += 1;
                continue;
            }
            let start = f;
            while f < poses.len() && speed[f] < 0.15 {
                f += 1;
            }
            if f - start >= min_len {
                let mid = &poses[(start + f) / 2];
                let yaw = facing(mid);
                let o = [mid[0][0], mid[0][1]];
                let clip: Vec<Pose> = poses[start..f]
                    .iter()
                    .map(|p| to_body(p, o, yaw, self.ground))
                    .collect();
                standing.push(Clip {
                    source: self.name.clone(),
                    start_frame: start,
                    poses: clip,
                    fps: self.fps,
                    stride_m: 0.0,
                });
            }
        }
        standing
    }
}

/// A still pose when the captures have no standing clip: the first frame of the slowest
/// cycle, its root over the origin.
fn still_clip(cycles: &[Clip]) -> Clip {
    let c = cycles
        .iter()
        .min_by(|a, b| a.speed().total_cmp(&b.speed()))
        .expect("non-empty");
    let mut p = c.poses[0];
    let r = p[0];
    for j in p.iter_mut() {
        j[0] -= r[0];
        j[1] -= r[1];
    }
    Clip {
        source: c.source.clone(),
        start_frame: c.start_frame,
        poses: vec![p, p],
        fps: c.fps,
        stride_m: 0.0,
    }
}

impl MotionLibrary {
    /// Builds the library from BVH files (CMU skeleton, see [`bvh`]).
    pub fn build(files: &[PathBuf], opts: &BvhOptions) -> Result<Self> {
        let mut cycles = Vec::new();
        let mut standing = Vec::new();
        let mut heights = Vec::new();
        for path in files {
            let m = bvh::read(path)?;
            let poses = m.poses(opts)?;
            if poses.len() < 2 {
                continue;
            }
            let capture = Capture::new(path.display().to_string(), poses, 1.0 / m.frame_time_s);
            let file_cycles = capture.gait_cycles();
            for clip in &file_cycles {
                heights.extend(clip.poses.iter().map(|p| p[HEAD_TOP][2]));
            }
            cycles.extend(file_cycles);
            let file_standing = capture.standing_clips();
            for clip in &file_standing {
                heights.extend(clip.poses.iter().map(|p| p[HEAD_TOP][2]));
            }
            standing.extend(file_standing);
        }
        if cycles.is_empty() {
            return Err(Error::Invalid(format!(
                "no walking gait cycle found in the motion files ({}): lift needs motion \
                 capture of walking",
                files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        if standing.is_empty() {
            standing.push(still_clip(&cycles));
        }
        let body_height_m = percentile(&mut heights, 0.5);
        Ok(MotionLibrary {
            cycles,
            standing,
            body_height_m,
        })
    }

    /// The cycle whose scaled speed is nearest, in ratio, to `speed`.
    fn cycle_for(&self, speed: f64, scale: f64) -> &Clip {
        self.cycles
            .iter()
            .min_by(|a, b| {
                let d = |c: &Clip| (speed.max(0.05) / (c.speed() * scale)).ln().abs();
                d(a).total_cmp(&d(b))
            })
            .expect("non-empty")
    }

    /// The standing clip to blend with `cycle`: the longest of the same capture (the same
    /// body) when there is one, else the longest of all.
    fn standing_for(&self, cycle: &Clip) -> &Clip {
        let same: Vec<&Clip> = self
            .standing
            .iter()
            .filter(|c| c.source == cycle.source)
            .collect();
        let pool = if same.is_empty() {
            self.standing.iter().collect()
        } else {
            same
        };
        pool.into_iter()
            .max_by_key(|c| c.poses.len())
            .expect("non-empty")
    }
}

/// What a lift did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LiftReport {
    /// Pedestrians given a body.
    pub pedestrians: usize,
    /// Of their present frames: walking, standing (blends counted by their larger part).
    pub walking_frames: usize,
    pub standing_frames: usize,
    /// Cycles and standing clips in the library.
    pub cycles: usize,
    pub standing_clips: usize,
}

/// Gives every box-only pedestrian of `scene` a body (see the module docs); the result has
/// them as pedestrian tracks with the same ids and no longer as box tracks. Cyclists stay
/// box-only.
pub fn lift_scene(scene: &Scene, lib: &MotionLibrary, report: &mut LiftReport) -> Result<Scene> {
    let mut out = scene.clone();
    out.box_tracks.retain(|b| !b.is_pedestrian());
    for b in scene.box_tracks.iter().filter(|b| b.is_pedestrian()) {
        if scene.pedestrians.iter().any(|p| p.id == b.id) {
            return Err(Error::Scene {
                scene: scene.id.clone(),
                message: format!(
                    "box-only pedestrian {:?} has the id of a pedestrian with a skeleton",
                    b.id
                ),
            });
        }
        let poses = lift_track(&scene.timestamps_us, &b.boxes, lib, report);
        report.pedestrians += 1;
        out.pedestrians.push(PedestrianTrack {
            id: b.id.clone(),
            poses,
        });
    }
    out.validate().map_err(|d| Error::Scene {
        scene: scene.id.clone(),
        message: format!("lifted scene is invalid: {d}"),
    })?;
    Ok(out)
}

/// The box a body occupies at one frame, as a detector would report it for the lift: the
/// root's horizontal position, from the lowest joint to the head top (plus
/// [`ANKLE_HEIGHT_M`] below the ankles), 0.6 × 0.6 m, heading the body's facing.
fn body_box(pose: &Pose, skeleton: crate::skeleton::Skeleton) -> VehicleBox {
    let bottom = pose.iter().map(|j| j[2]).fold(f64::INFINITY, f64::min) - ANKLE_HEIGHT_M;
    let top = pose.iter().map(|j| j[2]).fold(f64::NEG_INFINITY, f64::max);
    let heading = crate::motion_stats::facing(pose, skeleton).map_or(0.0, |f| f[1].atan2(f[0]));
    VehicleBox {
        center: [pose[0][0], pose[0][1], 0.5 * (bottom + top)],
        length: 0.6,
        width: 0.6,
        height: top - bottom,
        heading,
    }
}

/// Gives every pedestrian of `scene` (its poses in `skeleton`) a motion-capture body on its
/// own root track: each pose becomes the box a detector would see ([`body_box`]) and the
/// box track is lifted ([`lift_scene`]). The trajectories stay the scene's; the bodies
/// become the library's. Synthetic scenes re-bodied so train a network on real body
/// motion (issue 29: the demo's networks met the lifted bodies of real logs as motion they
/// had never seen). Ids and order are kept; box-only agents are kept as they are.
pub fn rebody_scene(
    scene: &Scene,
    skeleton: crate::skeleton::Skeleton,
    lib: &MotionLibrary,
    report: &mut LiftReport,
) -> Result<Scene> {
    if skeleton != crate::skeleton::Skeleton::Mrt {
        return Err(Error::Invalid(format!(
            "scene {}: its poses are in the {skeleton} skeleton, and the lift writes bodies in \
             the {} skeleton; one scene set holds one skeleton",
            scene.id,
            crate::skeleton::Skeleton::Mrt
        )));
    }
    let mut boxed = scene.clone();
    boxed.pedestrians.clear();
    for p in &scene.pedestrians {
        boxed.box_tracks.push(crate::scene::BoxTrack {
            id: p.id.clone(),
            category: Some(crate::scene::BOX_PEDESTRIAN.to_string()),
            boxes: p
                .poses
                .iter()
                .map(|q| q.as_ref().map(|q| body_box(q, skeleton)))
                .collect(),
        });
    }
    let mut lifted = lift_scene(&boxed, lib, report)?;
    // The lifted tracks come after the scene's own box-only ones: back to the input order.
    let mut by_id: std::collections::BTreeMap<String, PedestrianTrack> = lifted
        .pedestrians
        .drain(..)
        .map(|p| (p.id.clone(), p))
        .collect();
    lifted.pedestrians = scene
        .pedestrians
        .iter()
        .filter_map(|p| by_id.remove(&p.id))
        .collect();
    // The tracks are the same (new bodies on the same paths): so are their interactions.
    let mut interactions = scene.interactions.clone();
    interactions.retain_tracks_of(&lifted);
    lifted.interactions = interactions;
    Ok(lifted)
}

/// The id suffix of a re-bodied copy ([`rebody_training_scenes`]).
pub const REBODY_SUFFIX: &str = "+rebody";

/// A training augmentation: the scenes of `set` with the splits `segment` would give them
/// (`split_seed`, `fractions`; a scene's own split is kept) written into them, and beside
/// each training scene its re-bodied copy ([`rebody_scene`], id + [`REBODY_SUFFIX`]), so
/// the training split holds every track with both bodies and validation and test hold the
/// original scenes only, as they were.
pub fn rebody_training_scenes(
    set: &crate::format::SceneSet,
    lib: &MotionLibrary,
    split_seed: u64,
    fractions: [f64; 2],
    report: &mut LiftReport,
) -> Result<Vec<Scene>> {
    let roots: Vec<(String, Option<crate::scene::Split>)> = (0..set.len())
        .map(|i| set.read_scene_roots(i).map(|r| (r.id, r.split)))
        .collect::<Result<_>>()?;
    let ids: Vec<String> = roots.iter().map(|r| r.0.clone()).collect();
    let assigned = crate::segment::assign_splits(&ids, split_seed, fractions);
    let mut out = Vec::with_capacity(2 * set.len());
    for (i, (id, own)) in roots.into_iter().enumerate() {
        let mut scene = set.read_scene(i)?;
        let split = own.or_else(|| assigned.get(&id).copied());
        scene.split = split;
        if split == Some(crate::scene::Split::Train) {
            let mut copy = rebody_scene(&scene, set.skeleton(), lib, report)?;
            copy.id = format!("{id}{REBODY_SUFFIX}");
            copy.source = format!("{}+rebody", scene.source);
            out.push(scene);
            out.push(copy);
        } else {
            out.push(scene);
        }
    }
    Ok(out)
}

/// Lifts every scene of `set` and writes the result as a scene set at `out` (staged: whole
/// or not at all). The scenes' source becomes `<source>+lift`. The lift's bodies are in the
/// SPEC §1 skeleton, so a set of another skeleton is refused (one set holds one skeleton).
pub fn lift_set(
    set: &crate::format::SceneSet,
    lib: &MotionLibrary,
    out: &std::path::Path,
    write: crate::format::WriteOptions,
) -> Result<(crate::format::Manifest, LiftReport)> {
    if set.skeleton() != crate::skeleton::Skeleton::Mrt {
        return Err(Error::Invalid(format!(
            "{}: the set's poses are in the {} skeleton, and the lift writes bodies in the {} \
             skeleton; one scene set holds one skeleton",
            set.dir().display(),
            set.skeleton(),
            crate::skeleton::Skeleton::Mrt
        )));
    }
    let mut report = LiftReport {
        cycles: lib.cycles.len(),
        standing_clips: lib.standing.len(),
        ..Default::default()
    };
    let mut scenes = Vec::with_capacity(set.len());
    for i in 0..set.len() {
        let mut s = lift_scene(&set.read_scene(i)?, lib, &mut report)?;
        s.source = format!("{}+lift", s.source);
        scenes.push(s);
    }
    let manifest = crate::format::write_scenes(out, &scenes, write)?;
    Ok((manifest, report))
}

/// Walking state with hysteresis thresholds, m/s.
const WALK_ON: f64 = 0.4;
const WALK_OFF: f64 = 0.25;
/// Blend time between walking and standing, s.
const BLEND_S: f64 = 0.4;
/// Largest turn rate of the body, rad/s.
const MAX_TURN: f64 = 2.0 * PI;

/// The poses of one track (see the module docs).
fn lift_track(
    times: &[i64],
    boxes: &[Option<VehicleBox>],
    lib: &MotionLibrary,
    report: &mut LiftReport,
) -> Vec<Option<Pose>> {
    let n = times.len();
    let mut out = vec![None; n];
    let mut heights: Vec<f64> = boxes.iter().flatten().map(|b| b.height).collect();
    if heights.is_empty() {
        return out;
    }
    let scale = percentile(&mut heights, 0.5) / lib.body_height_m;
    // Runs of consecutive present frames.
    let mut runs = Vec::new();
    let mut f = 0;
    while f < n {
        if boxes[f].is_none() {
            f += 1;
            continue;
        }
        let start = f;
        while f < n && boxes[f].is_some() {
            f += 1;
        }
        runs.push((start, f));
    }
    // One cycle for the whole track, by its mean walking speed over every run, so that a
    // track broken by gaps keeps one body (a library of several captures holds several).
    let (mut sum, mut count) = (0.0, 0usize);
    for &(start, end) in &runs {
        let (b, t) = run_boxes(times, boxes, start, end);
        let m = run_motion(&b, &t);
        for (s, _) in m.speed.iter().zip(&m.walking).filter(|(_, w)| **w) {
            sum += s;
            count += 1;
        }
    }
    let mean_walk = if count == 0 { 1.0 } else { sum / count as f64 };
    let cycle = lib.cycle_for(mean_walk, scale);
    for (start, end) in runs {
        lift_run(
            times, boxes, start, end, scale, cycle, lib, report, &mut out,
        );
    }
    out
}

/// The boxes and times (s) of the run of present frames `start..end`.
fn run_boxes(
    times: &[i64],
    boxes: &[Option<VehicleBox>],
    start: usize,
    end: usize,
) -> (Vec<VehicleBox>, Vec<f64>) {
    (
        (start..end).map(|f| boxes[f].expect("present")).collect(),
        (start..end).map(|f| times[f] as f64 / US_PER_S).collect(),
    )
}

/// Gives the run of present frames `start..end` of a track its poses in `out`: the track's
/// gait `cycle` (the one nearest its walking speed) time-warped to the track's speed,
/// blended with a standing clip where the track stands, turned towards the motion (or the
/// box heading).
#[allow(clippy::too_many_arguments)]
fn lift_run(
    times: &[i64],
    boxes: &[Option<VehicleBox>],
    start: usize,
    end: usize,
    scale: f64,
    cycle: &Clip,
    lib: &MotionLibrary,
    report: &mut LiftReport,
    out: &mut [Option<Pose>],
) {
    let (b, t) = run_boxes(times, boxes, start, end);
    let m = b.len();
    let RunMotion {
        vel,
        speed,
        walking,
    } = run_motion(&b, &t);
    let stand = lib.standing_for(cycle);
    let stride = cycle.stride_m * scale;
    // Every pose of the track gets the cycle's bone lengths (its first frame's).
    let bones = bone_lengths(&cycle.poses[0]);
    let mut phase = 0.0f64;
    let mut w = if walking[0] { 1.0 } else { 0.0 };
    let mut heading = if walking[0] {
        vel[0][1].atan2(vel[0][0])
    } else {
        b[0].heading
    };
    for i in 0..m {
        let dt = if i == 0 { 0.0 } else { t[i] - t[i - 1] };
        if i > 0 {
            let target = if walking[i] { 1.0 } else { 0.0 };
            let step = dt / BLEND_S;
            w = if target > w {
                (w + step).min(1.0)
            } else {
                (w - step).max(0.0)
            };
            if w > 0.0 {
                phase = (phase + dt * speed[i] / stride).fract();
            }
            let want = if walking[i] {
                vel[i][1].atan2(vel[i][0])
            } else {
                b[i].heading
            };
            let d = wrap_angle(want - heading);
            let lim = MAX_TURN * dt;
            heading = wrap_angle(heading + d.clamp(-lim, lim));
        }
        let walk_pose = cycle.at(phase * (cycle.poses.len() - 1) as f64);
        let stand_pose = stand.at(back_and_forth(
            (t[i] - t[0]) * stand.fps,
            (stand.poses.len() - 1) as f64,
        ));
        let local = with_bone_lengths(&lerp_pose(&stand_pose, &walk_pose, w), &bones);
        if w >= 0.5 {
            report.walking_frames += 1;
        } else {
            report.standing_frames += 1;
        }
        let pose = place_on_box(&local, &b[i], heading, scale);
        debug_assert_eq!(pose.len(), NUM_JOINTS);
        out[start + i] = Some(pose);
    }
}

/// The smoothed velocity, speed and walking state of each frame of a run of boxes `b` at
/// times `t` (s).
struct RunMotion {
    vel: Vec<[f64; 2]>,
    speed: Vec<f64>,
    walking: Vec<bool>,
}

/// The box centres' velocity (central differences, then a 5-frame moving average) and the
/// walking state with hysteresis ([`WALK_ON`], [`WALK_OFF`]); a run of one or two frames
/// stands.
fn run_motion(b: &[VehicleBox], t: &[f64]) -> RunMotion {
    let m = b.len();
    let raw: Vec<[f64; 2]> = (0..m)
        .map(|i| {
            let (a, c) = (i.saturating_sub(1), (i + 1).min(m - 1));
            if a == c {
                return [0.0, 0.0];
            }
            let dt = t[c] - t[a];
            [
                (b[c].center[0] - b[a].center[0]) / dt,
                (b[c].center[1] - b[a].center[1]) / dt,
            ]
        })
        .collect();
    let vel: Vec<[f64; 2]> = (0..m)
        .map(|i| {
            let (a, c) = (i.saturating_sub(2), (i + 2).min(m - 1));
            let k = (c - a + 1) as f64;
            let s = raw[a..=c]
                .iter()
                .fold([0.0, 0.0], |s, v| [s[0] + v[0], s[1] + v[1]]);
            [s[0] / k, s[1] / k]
        })
        .collect();
    let speed: Vec<f64> = vel.iter().map(|v| v[0].hypot(v[1])).collect();
    let mut walking = vec![false; m];
    let mut state = m >= 3 && speed[0] > WALK_ON;
    for i in 0..m {
        if m >= 3 {
            if state && speed[i] < WALK_OFF {
                state = false;
            } else if !state && speed[i] > WALK_ON {
                state = true;
            }
        }
        walking[i] = state;
    }
    RunMotion {
        vel,
        speed,
        walking,
    }
}

/// Frame `x` of a clip of `last` + 1 frames played back and forth (no jump at its ends).
fn back_and_forth(x: f64, last: f64) -> f64 {
    if last > 0.0 {
        let r = x % (2.0 * last);
        if r > last { 2.0 * last - r } else { r }
    } else {
        0.0
    }
}

/// Body-frame pose `local`, scaled by `scale`, turned to `heading` and placed on box `bx`:
/// the root over its centre, heights above its bottom face.
fn place_on_box(local: &Pose, bx: &VehicleBox, heading: f64, scale: f64) -> Pose {
    let (s, c) = heading.sin_cos();
    let ground = bx.center[2] - bx.height / 2.0;
    std::array::from_fn(|j| {
        let p = local[j];
        let (x, y) = (p[0] * scale, p[1] * scale);
        [
            bx.center[0] + c * x - s * y,
            bx.center[1] + s * x + c * y,
            ground + p[2] * scale,
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_and_forth_interpolation_and_body_frame() {
        let p: Pose = std::array::from_fn(|j| [j as f64, 1.0, 2.0]);
        let b = to_body(&p, [0.0, 1.0], PI / 2.0, 0.5);
        // (x, 0) rotated by −90° → (0, −x).
        assert!((b[3][0]).abs() < 1e-12 && (b[3][1] + 3.0).abs() < 1e-12);
        assert!((b[3][2] - 1.5).abs() < 1e-12);
        let mut q = p;
        q[L_HIP] = [0.0, 1.0, 0.0];
        q[R_HIP] = [0.0, -1.0, 0.0];
        assert!(facing(&q).abs() < 1e-12, "left +y → facing +x");
    }
}
