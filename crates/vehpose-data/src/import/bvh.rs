//! BVH motion capture (SPEC §2) → 15-joint poses by forward kinematics.
//!
//! The parser reads the hierarchy (`ROOT`/`JOINT` with `OFFSET`, `CHANNELS` in any order,
//! `End Site`) and the motion block (`Frames:`, `Frame Time:`, one row of channel values
//! per frame); errors name the file, the line and the problem. Forward kinematics: each
//! joint's local transform is the translation `OFFSET` (+ its position channels) and the
//! rotation channels composed in the order listed (`Zrotation Yrotation Xrotation` →
//! R = R_z·R_y·R_x, degrees); a joint's global transform is its parent's times its local
//! one, and a joint's position is the origin of its global transform. Bone lengths are thus
//! exactly constant.
//!
//! # The CMU 31-joint skeleton → our 15 joints
//!
//! The position of the named BVH joint (both spellings of the CMU conversions are
//! accepted: `LeftUpLeg`/`LeftHip`, ...):
//!
//! | ours | CMU BVH joint |
//! | --- | --- |
//! | pelvis | `Hips` (the root) |
//! | left/right hip | `LeftUpLeg` / `LeftHip` (the femur's start, after `LHipJoint`) |
//! | left/right knee | `LeftLeg` / `LeftKnee` |
//! | left/right ankle | `LeftFoot` / `LeftAnkle` |
//! | neck | the parent of `Head`'s parent (`lowerneck`, or `Neck` when `Neck1` follows): the base of the neck, where the collar bones start |
//! | head top | `Head`'s `End Site` |
//! | left/right shoulder | `LeftArm` / `LeftShoulder` (the humerus' start, after the collar bone) |
//! | left/right elbow | `LeftForeArm` / `LeftElbow` |
//! | left/right wrist | `LeftWrist` / `LeftHand` (the first present) |
//!
//! Units: multiplied by [`BvhOptions::unit_scale`] (CMU: 0.056444 m per unit, i.e.
//! (1/0.45)·2.54 cm); axes: y up → z up by [`y_up_to_z_up`](super::y_up_to_z_up).
//! Several files of one capture session share the CMU world frame, so poses keep their
//! world positions and several files can form one multi-person scene ([`import`]).

use super::{Import, ImportReport, y_up_to_z_up};
use crate::error::{Error, Result};
use crate::scene::{PedestrianTrack, Scene, US_PER_S};
use crate::skeleton::Skeleton;
use crate::skeleton::{NUM_JOINTS, Pose};
use std::path::{Path, PathBuf};

/// CMU mocap units to metres.
pub const CMU_UNIT_M: f64 = 0.056444;

/// A channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Position(usize),
    Rotation(usize),
}

/// One joint of the hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// The `End Site` offset, if the joint has one.
    pub end_site: Option<[f64; 3]>,
    /// Index of the joint's first channel in a frame's row.
    pub first_channel: usize,
}

/// A parsed BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub path: PathBuf,
    pub joints: Vec<BvhJoint>,
    pub frame_time_s: f64,
    /// One row of channel values per frame.
    pub data: Vec<Vec<f64>>,
}

/// Options of the conversion to our skeleton.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhOptions {
    /// Metres per BVH unit (default [`CMU_UNIT_M`]).
    pub unit_scale: f64,
    /// The file is y up (BVH convention; default true): rotate to z up.
    pub y_up: bool,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            unit_scale: CMU_UNIT_M,
            y_up: true,
        }
    }
}

struct Tokens<'a> {
    path: &'a Path,
    toks: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn line(&self) -> usize {
        self.toks
            .get(self.pos)
            .or(self.toks.last())
            .map_or(0, |t| t.0)
    }

    fn err(&self, msg: impl Into<String>) -> Error {
        Error::record(self.path, format!("line {}", self.line()), msg)
    }

    fn next(&mut self, what: &str) -> Result<&'a str> {
        let t = self
            .toks
            .get(self.pos)
            .ok_or_else(|| self.err(format!("unexpected end of file, expected {what}")))?;
        self.pos += 1;
        Ok(t.1)
    }

    fn expect(&mut self, word: &str) -> Result<()> {
        let t = self.next(&format!("`{word}`"))?;
        if t != word {
            self.pos -= 1;
            return Err(self.err(format!("expected `{word}`, found `{t}`")));
        }
        Ok(())
    }

    fn number(&mut self, what: &str) -> Result<f64> {
        let t = self.next(what)?;
        let v: f64 = t.parse().map_err(|_| {
            self.pos -= 1;
            self.err(format!("expected {what} (a number), found `{t}`"))
        })?;
        if !v.is_finite() {
            self.pos -= 1;
            return Err(self.err(format!("{what} is not finite ({t})")));
        }
        Ok(v)
    }

    fn vec3(&mut self, what: &str) -> Result<[f64; 3]> {
        Ok([self.number(what)?, self.number(what)?, self.number(what)?])
    }
}

/// Parses one joint's header (after `ROOT`/`JOINT`: name, `{`, `OFFSET`, `CHANNELS`) and
/// pushes it; returns its index.
fn parse_joint_header(
    t: &mut Tokens<'_>,
    joints: &mut Vec<BvhJoint>,
    parent: Option<usize>,
    channels: &mut usize,
) -> Result<usize> {
    let name = t.next("a joint name")?.to_string();
    t.expect("{")?;
    t.expect("OFFSET")?;
    let offset = t.vec3("an OFFSET value")?;
    let mut chans = Vec::new();
    if t.toks.get(t.pos).map(|x| x.1) == Some("CHANNELS") {
        t.pos += 1;
        let n = t.number("the channel count")?;
        if n < 0.0 || n.fract() != 0.0 || n > 6.0 {
            return Err(t.err(format!("channel count {n} is not 0..=6")));
        }
        for _ in 0..n as usize {
            let c = t.next("a channel name")?;
            let axis = |c: &str| match c.chars().next() {
                Some('X' | 'x') => Some(0),
                Some('Y' | 'y') => Some(1),
                Some('Z' | 'z') => Some(2),
                _ => None,
            };
            let ch = match (axis(c), &c.get(1..).unwrap_or("").to_ascii_lowercase()[..]) {
                (Some(a), "position") => Channel::Position(a),
                (Some(a), "rotation") => Channel::Rotation(a),
                _ => {
                    t.pos -= 1;
                    return Err(t.err(format!("unknown channel `{c}`")));
                }
            };
            chans.push(ch);
        }
    }
    let index = joints.len();
    joints.push(BvhJoint {
        name,
        parent,
        offset,
        first_channel: *channels,
        channels: chans,
        end_site: None,
    });
    *channels += joints[index].channels.len();
    Ok(index)
}

/// Parses the joint tree after `ROOT`, depth first, with an explicit stack of the open
/// joints (not recursion), so that a file nested however deep cannot overflow the stack.
fn parse_hierarchy(
    t: &mut Tokens<'_>,
    joints: &mut Vec<BvhJoint>,
    channels: &mut usize,
) -> Result<()> {
    let mut open: Vec<usize> = Vec::new();
    let mut parent = None;
    loop {
        open.push(parse_joint_header(t, joints, parent, channels)?);
        // The open joint's body, until a child starts or the root closes.
        loop {
            let index = *open.last().expect("an open joint");
            match t.next("`JOINT`, `End Site` or `}`")? {
                "JOINT" => {
                    parent = Some(index);
                    break;
                }
                "End" => {
                    t.expect("Site")?;
                    t.expect("{")?;
                    t.expect("OFFSET")?;
                    joints[index].end_site = Some(t.vec3("an End Site OFFSET value")?);
                    t.expect("}")?;
                }
                "}" => {
                    open.pop();
                    if open.is_empty() {
                        return Ok(());
                    }
                }
                other => {
                    t.pos -= 1;
                    return Err(t.err(format!(
                        "expected `JOINT`, `End Site` or `}}`, found `{other}`"
                    )));
                }
            }
        }
    }
}

/// Reads and parses a BVH file.
pub fn read(path: &Path) -> Result<Motion> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(path, &text)
}

/// Parses BVH text (`path` names it in errors).
pub fn parse(path: &Path, text: &str) -> Result<Motion> {
    let toks: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .flat_map(|(i, l)| l.split_whitespace().map(move |w| (i + 1, w)))
        .collect();
    let mut t = Tokens { path, toks, pos: 0 };
    t.expect("HIERARCHY")?;
    t.expect("ROOT")?;
    let mut joints = Vec::new();
    let mut channels = 0;
    parse_hierarchy(&mut t, &mut joints, &mut channels)?;
    t.expect("MOTION")?;
    t.expect("Frames:")?;
    let frames = t.number("the frame count")?;
    if frames < 0.0 || frames.fract() != 0.0 {
        return Err(t.err(format!("frame count {frames} is not a whole number")));
    }
    t.expect("Frame")?;
    t.expect("Time:")?;
    let frame_time_s = t.number("the frame time")?;
    if frame_time_s <= 0.0 {
        return Err(t.err(format!("frame time {frame_time_s} is not positive")));
    }
    // The count is bounded by what the file holds before anything is allocated for it.
    let remaining = t.toks.len() - t.pos;
    if frames > 0.0 && channels == 0 {
        return Err(t.err(format!(
            "the header announces {frames} frames, but the hierarchy declares no channels"
        )));
    }
    let at_most = remaining.div_ceil(channels.max(1));
    if frames > at_most as f64 {
        return Err(t.err(format!(
            "the header announces {frames} frames, but the file holds {remaining} values \
             after it: at most {at_most} frames of {channels} channels"
        )));
    }
    let mut data = Vec::with_capacity(frames as usize);
    for f in 0..frames as usize {
        let line = t.toks.get(t.pos).map(|x| x.0);
        let mut row = Vec::with_capacity(channels);
        for c in 0..channels {
            if t.toks.get(t.pos).map(|x| x.0) != line {
                return Err(t.err(format!(
                    "frame {f} has {c} values, expected {channels} (one per channel)"
                )));
            }
            row.push(t.number(&format!("frame {f} channel {c}"))?);
        }
        if t.toks.get(t.pos).map(|x| x.0) == line && line.is_some() {
            return Err(t.err(format!(
                "frame {f} has more than {channels} values (one per channel)"
            )));
        }
        data.push(row);
    }
    if t.pos < t.toks.len() {
        return Err(t.err(format!(
            "more data after the {frames} frames the header announces"
        )));
    }
    Ok(Motion {
        path: path.to_path_buf(),
        joints,
        frame_time_s,
        data,
    })
}

type Mat3 = [[f64; 3]; 3];

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn mat_vec(a: &Mat3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

fn axis_rotation(axis: usize, deg: f64) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

/// Which BVH positions make our 15 joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Joint(usize),
    EndSite(usize),
}

impl Motion {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.data.len()
    }

    fn find(&self, names: &[&str]) -> Option<usize> {
        names
            .iter()
            .find_map(|n| self.joints.iter().position(|j| j.name == *n))
    }

    /// The BVH joints of our 15 (see the module docs), or an error naming the missing one.
    fn mapping(&self) -> Result<[Source; NUM_JOINTS]> {
        let need = |names: &[&str]| {
            self.find(names).map(Source::Joint).ok_or_else(|| {
                Error::schema(
                    &self.path,
                    format!(
                        "no joint {} in the hierarchy (not a CMU skeleton?)",
                        names.join(" or ")
                    ),
                )
            })
        };
        let head = self.find(&["Head"]).ok_or_else(|| {
            Error::schema(
                &self.path,
                "no joint Head in the hierarchy (not a CMU skeleton?)",
            )
        })?;
        let neck = self.joints[head]
            .parent
            .and_then(|p| self.joints[p].parent)
            .ok_or_else(|| Error::schema(&self.path, "Head has no grandparent joint"))?;
        if self.joints[head].end_site.is_none() {
            return Err(Error::schema(
                &self.path,
                "Head has no End Site (the head top)",
            ));
        }
        Ok([
            need(&["Hips"])?,
            need(&["LeftUpLeg", "LeftHip"])?,
            need(&["LeftLeg", "LeftKnee"])?,
            need(&["LeftFoot", "LeftAnkle"])?,
            need(&["RightUpLeg", "RightHip"])?,
            need(&["RightLeg", "RightKnee"])?,
            need(&["RightFoot", "RightAnkle"])?,
            Source::Joint(neck),
            Source::EndSite(head),
            need(&["LeftArm", "LeftShoulder"])?,
            need(&["LeftForeArm", "LeftElbow"])?,
            need(&["LeftWrist", "LeftHand"])?,
            need(&["RightArm", "RightShoulder"])?,
            need(&["RightForeArm", "RightElbow"])?,
            need(&["RightWrist", "RightHand"])?,
        ])
    }

    /// Global positions (file units and axes) of every joint at frame `f`, and of each
    /// joint's end site.
    pub fn global_positions(&self, f: usize) -> (Vec<[f64; 3]>, Vec<Option<[f64; 3]>>) {
        let row = &self.data[f];
        let n = self.joints.len();
        let mut rot: Vec<Mat3> = Vec::with_capacity(n);
        let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
        let mut ends = Vec::with_capacity(n);
        for j in &self.joints {
            let mut t = j.offset;
            let mut r: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            for (k, c) in j.channels.iter().enumerate() {
                let v = row[j.first_channel + k];
                match *c {
                    Channel::Position(a) => t[a] += v,
                    Channel::Rotation(a) => r = mat_mul(&r, &axis_rotation(a, v)),
                }
            }
            let (g_rot, g_pos) = match j.parent {
                None => (r, t),
                Some(p) => {
                    let d = mat_vec(&rot[p], t);
                    (
                        mat_mul(&rot[p], &r),
                        [pos[p][0] + d[0], pos[p][1] + d[1], pos[p][2] + d[2]],
                    )
                }
            };
            ends.push(j.end_site.map(|e| {
                let d = mat_vec(&g_rot, e);
                [g_pos[0] + d[0], g_pos[1] + d[1], g_pos[2] + d[2]]
            }));
            rot.push(g_rot);
            pos.push(g_pos);
        }
        (pos, ends)
    }

    /// Our 15-joint pose at every frame, in metres, z up (see the module docs).
    pub fn poses(&self, opts: &BvhOptions) -> Result<Vec<Pose>> {
        if !(opts.unit_scale.is_finite() && opts.unit_scale > 0.0) {
            return Err(Error::Invalid(format!(
                "unit scale must be a positive number, got {}",
                opts.unit_scale
            )));
        }
        let map = self.mapping()?;
        Ok((0..self.frames())
            .map(|f| {
                let (pos, ends) = self.global_positions(f);
                std::array::from_fn(|k| {
                    let p = match map[k] {
                        Source::Joint(j) => pos[j],
                        Source::EndSite(j) => ends[j].expect("checked in mapping"),
                    };
                    let p = p.map(|v| v * opts.unit_scale);
                    if opts.y_up { y_up_to_z_up(p) } else { p }
                })
            })
            .collect())
    }

    /// The frame timestamps, microseconds from 0.
    pub fn timestamps_us(&self) -> Vec<i64> {
        (0..self.frames())
            .map(|f| (f as f64 * self.frame_time_s * US_PER_S).round() as i64)
            .collect()
    }
}

/// Imports BVH files: one scene per file (id: the file stem), or with `one_scene` a single
/// multi-person scene named `one_scene` with one pedestrian per file (the files must share
/// the frame time and, as CMU captures of one session do, the world frame; the time base is
/// the longest file's, a shorter file's person is absent after its last frame).
pub fn import(files: &[PathBuf], opts: &BvhOptions, one_scene: Option<&str>) -> Result<Import> {
    let mut report = ImportReport::new("bvh");
    let mut motions = Vec::new();
    for f in files {
        let m = read(f)?;
        report.files += 1;
        report.records += m.frames();
        if m.frames() == 0 {
            return Err(Error::record(f, "MOTION", "the file has no frames"));
        }
        let poses = m.poses(opts)?;
        motions.push((m, poses));
    }
    let mut scenes = Vec::new();
    match one_scene {
        None => {
            for (m, poses) in motions {
                let id = super::stem(&m.path);
                scenes.push(Scene {
                    id: id.clone(),
                    source: "bvh".into(),
                    split: None,
                    timestamps_us: m.timestamps_us(),
                    pedestrians: vec![PedestrianTrack {
                        id,
                        poses: poses.into_iter().map(Some).collect(),
                    }],
                    vehicles: vec![],
                    box_tracks: vec![],
                    interactions: Default::default(),
                });
            }
        }
        Some(name) => {
            let Some(first) = motions.first() else {
                return Err(Error::Invalid("no BVH file given".into()));
            };
            let dt = first.0.frame_time_s;
            if let Some((m, _)) = motions
                .iter()
                .find(|(m, _)| (m.frame_time_s - dt).abs() > 1e-9)
            {
                return Err(Error::record(
                    &m.path,
                    "MOTION",
                    format!(
                        "frame time {} s differs from {} s of {}: files of one scene share the \
                         frame time",
                        m.frame_time_s,
                        dt,
                        first.0.path.display()
                    ),
                ));
            }
            let longest = motions
                .iter()
                .max_by_key(|(m, _)| m.frames())
                .expect("non-empty");
            let timestamps_us = longest.0.timestamps_us();
            let n = timestamps_us.len();
            let mut pedestrians = Vec::new();
            for (m, poses) in motions {
                let mut id = super::stem(&m.path);
                while pedestrians.iter().any(|p: &PedestrianTrack| p.id == id) {
                    id.push('_');
                }
                let mut slots: Vec<Option<Pose>> = poses.into_iter().map(Some).collect();
                slots.resize(n, None);
                pedestrians.push(PedestrianTrack { id, poses: slots });
            }
            scenes.push(Scene {
                id: name.to_string(),
                source: "bvh".into(),
                split: None,
                timestamps_us,
                pedestrians,
                vehicles: vec![],
                box_tracks: vec![],
                interactions: Default::default(),
            });
        }
    }
    for s in &scenes {
        report.count(s);
    }
    Ok(Import {
        scenes,
        report,
        skeleton: Skeleton::Mrt,
    })
}
