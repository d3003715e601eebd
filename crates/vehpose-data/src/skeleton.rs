//! The 15-joint skeletons of a scene set and their 5 body parts, the grouping used by the
//! Temporal Body Partition Module (paper §3.2, TBIFormer).
//!
//! Two skeletons exist (SPEC §1 and §2a), both with 15 joints and the pelvis first, so every
//! buffer keeps its shape; what differs is which joint each index is. [`Skeleton`] names
//! them; [`Joint`], [`JOINT_NAMES`] and [`BONES`] are the SPEC §1 (MRT) one's, which the
//! synthetic scenes, the lift and most importers write.

use serde::{Deserialize, Serialize};

/// Number of joints of every pose in vehpose.
pub const NUM_JOINTS: usize = 15;
/// Coordinate values of one pose in a flat buffer (joint-major, x y z): `NUM_JOINTS × 3`.
pub const POSE_VALUES: usize = NUM_JOINTS * 3;

/// Index of the root joint (pelvis); trajectories, groups and FDE use it.
pub const ROOT: usize = 0;

/// One joint of the 15-joint skeleton, in storage order (SPEC §1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(usize)]
pub enum Joint {
    Pelvis = 0,
    LeftHip = 1,
    LeftKnee = 2,
    LeftAnkle = 3,
    RightHip = 4,
    RightKnee = 5,
    RightAnkle = 6,
    Neck = 7,
    HeadTop = 8,
    LeftShoulder = 9,
    LeftElbow = 10,
    LeftWrist = 11,
    RightShoulder = 12,
    RightElbow = 13,
    RightWrist = 14,
}

impl Joint {
    /// All joints in storage order.
    pub const ALL: [Joint; NUM_JOINTS] = [
        Joint::Pelvis,
        Joint::LeftHip,
        Joint::LeftKnee,
        Joint::LeftAnkle,
        Joint::RightHip,
        Joint::RightKnee,
        Joint::RightAnkle,
        Joint::Neck,
        Joint::HeadTop,
        Joint::LeftShoulder,
        Joint::LeftElbow,
        Joint::LeftWrist,
        Joint::RightShoulder,
        Joint::RightElbow,
        Joint::RightWrist,
    ];

    /// Index of the joint in a pose array.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake_case name used in file column names (`pelvis_x`, `left_hip_y`, ...).
    pub const fn name(self) -> &'static str {
        JOINT_NAMES[self as usize]
    }

    /// The joint's parent in the kinematic tree (the pelvis has none).
    pub const fn parent(self) -> Option<Joint> {
        use Joint::*;
        match self {
            Pelvis => None,
            LeftHip | RightHip | Neck => Some(Pelvis),
            LeftKnee => Some(LeftHip),
            LeftAnkle => Some(LeftKnee),
            RightKnee => Some(RightHip),
            RightAnkle => Some(RightKnee),
            HeadTop | LeftShoulder | RightShoulder => Some(Neck),
            LeftElbow => Some(LeftShoulder),
            LeftWrist => Some(LeftElbow),
            RightElbow => Some(RightShoulder),
            RightWrist => Some(RightElbow),
        }
    }
}

/// Joint names in storage order, as used in column names.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_hip",
    "right_knee",
    "right_ankle",
    "neck",
    "head_top",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
];

/// The 14 bones as (parent, child) joint indices: every non-root joint to its parent.
pub const BONES: [(usize, usize); NUM_JOINTS - 1] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (0, 4),
    (4, 5),
    (5, 6),
    (0, 7),
    (7, 8),
    (7, 9),
    (9, 10),
    (10, 11),
    (7, 12),
    (12, 13),
    (13, 14),
];

/// A body part of the Temporal Body Partition Module: the trunk and the four limbs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyPart {
    Trunk,
    LeftArm,
    RightArm,
    LeftLeg,
    RightLeg,
}

/// Number of body parts (TBIFormer's partition).
pub const NUM_BODY_PARTS: usize = 5;

impl BodyPart {
    /// The parts in token order.
    pub const ALL: [BodyPart; NUM_BODY_PARTS] = [
        BodyPart::Trunk,
        BodyPart::LeftArm,
        BodyPart::RightArm,
        BodyPart::LeftLeg,
        BodyPart::RightLeg,
    ];

    /// The joints of this part, by joint index (SPEC §1: grouping by joint, not by DCT
    /// coefficient as the reference code does).
    pub const fn joints(self) -> [usize; 3] {
        match self {
            BodyPart::Trunk => [0, 7, 8],
            BodyPart::LeftArm => [9, 10, 11],
            BodyPart::RightArm => [12, 13, 14],
            BodyPart::LeftLeg => [1, 2, 3],
            BodyPart::RightLeg => [4, 5, 6],
        }
    }

    /// Human-readable name.
    pub const fn name(self) -> &'static str {
        match self {
            BodyPart::Trunk => "trunk",
            BodyPart::LeftArm => "left_arm",
            BodyPart::RightArm => "right_arm",
            BodyPart::LeftLeg => "left_leg",
            BodyPart::RightLeg => "right_leg",
        }
    }
}

/// The joint layout of a scene set. Every importer says which one it writes; segmentation,
/// training, metrics, figures and the viewer follow the set's; a run trained on one refuses
/// samples of the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Skeleton {
    /// SPEC §1: the MRT/TBIFormer order with a head-top joint (synthetic scenes, the lift,
    /// MRT arrays, BVH, the SMPL → MRT map). Sets written before skeletons were recorded
    /// are this one.
    #[default]
    Mrt,
    /// SPEC §2a: Waymo-3DSkelMo's 15 SMPL joints (right side first, spine3, no head joint),
    /// on which the paper's numbers are.
    Skelmo,
}

/// Joint names of [`Skeleton::Skelmo`] in storage order (SPEC §2a).
pub const SKELMO_JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "spine3",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
];

/// The bones of [`Skeleton::Skelmo`] as (parent, child): legs from the pelvis, the spine
/// pelvis → spine3 → neck, the arms from the neck (SMPL's collars are not kept).
pub const SKELMO_BONES: [(usize, usize); NUM_JOINTS - 1] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (0, 4),
    (4, 5),
    (5, 6),
    (0, 7),
    (7, 8),
    (8, 9),
    (9, 10),
    (10, 11),
    (8, 12),
    (12, 13),
    (13, 14),
];

impl Skeleton {
    /// Both skeletons.
    pub const ALL: [Skeleton; 2] = [Skeleton::Mrt, Skeleton::Skelmo];

    /// The name used in manifests, reports and on the command line (`mrt`, `skelmo`).
    pub const fn name(self) -> &'static str {
        match self {
            Skeleton::Mrt => "mrt",
            Skeleton::Skelmo => "skelmo",
        }
    }

    /// What the skeleton is, in a few words (for reports).
    pub const fn description(self) -> &'static str {
        match self {
            Skeleton::Mrt => "SPEC §1: MRT/TBIFormer order, with head top",
            Skeleton::Skelmo => "Waymo-3DSkelMo: 15 SMPL joints, spine3, no head joint",
        }
    }

    /// A skeleton by [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Joint names in storage order (the prefixes of the native format's columns).
    pub const fn joint_names(self) -> &'static [&'static str; NUM_JOINTS] {
        match self {
            Skeleton::Mrt => &JOINT_NAMES,
            Skeleton::Skelmo => &SKELMO_JOINT_NAMES,
        }
    }

    /// Index of the joint called `name`.
    pub fn joint(self, name: &str) -> Option<usize> {
        self.joint_names().iter().position(|n| *n == name)
    }

    /// The bones as (parent, child), parents before children.
    pub const fn bones(self) -> &'static [(usize, usize); NUM_JOINTS - 1] {
        match self {
            Skeleton::Mrt => &BONES,
            Skeleton::Skelmo => &SKELMO_BONES,
        }
    }

    /// The joints of a body part of the TBPM (paper §3.2): for 3DSkelMo the trunk is
    /// pelvis, spine3 and neck (SPEC §2a), the limbs are by side.
    pub const fn part_joints(self, part: BodyPart) -> [usize; 3] {
        match self {
            Skeleton::Mrt => part.joints(),
            Skeleton::Skelmo => match part {
                BodyPart::Trunk => [0, 7, 8],
                BodyPart::LeftArm => [12, 13, 14],
                BodyPart::RightArm => [9, 10, 11],
                BodyPart::LeftLeg => [4, 5, 6],
                BodyPart::RightLeg => [1, 2, 3],
            },
        }
    }

    /// (left hip, right hip, left shoulder, right shoulder): the joints that give a body
    /// its facing direction.
    pub const fn hips_and_shoulders(self) -> [usize; 4] {
        match self {
            Skeleton::Mrt => [1, 4, 9, 12],
            Skeleton::Skelmo => [4, 1, 12, 9],
        }
    }
}

/// Where [`Skeleton::from_mrt`] puts 3DSkelMo's spine3 on the pelvis → neck line: SMPL's
/// mean shape has spine3 about 0.31 m above the pelvis and the neck 0.51 m.
pub const SPINE3_FRACTION: f64 = 0.6;

impl Skeleton {
    /// An SPEC §1 pose in this skeleton's layout: the same joints reordered, and for
    /// 3DSkelMo the head top dropped and spine3 placed at [`SPINE3_FRACTION`] of the way
    /// from the pelvis to the neck. For synthetic scenes and tests in the other skeleton;
    /// real 3DSkelMo poses come from SMPL (`vehpose import skelmo`).
    pub fn from_mrt(self, pose: &Pose) -> Pose {
        match self {
            Skeleton::Mrt => *pose,
            Skeleton::Skelmo => std::array::from_fn(|j| match SKELMO_JOINT_NAMES[j] {
                "spine3" => {
                    let (p, n) = (pose[Joint::Pelvis.index()], pose[Joint::Neck.index()]);
                    std::array::from_fn(|a| p[a] + SPINE3_FRACTION * (n[a] - p[a]))
                }
                name => {
                    pose[Skeleton::Mrt
                        .joint(name)
                        .expect("a joint of both skeletons")]
                }
            }),
        }
    }
}

impl std::fmt::Display for Skeleton {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A 3D pose: 15 joints × (x, y, z) in metres, world frame (z up).
pub type Pose = [[f64; 3]; NUM_JOINTS];

/// Length of every bone of a pose, in [`BONES`] order.
pub fn bone_lengths(pose: &Pose) -> [f64; NUM_JOINTS - 1] {
    let mut out = [0.0; NUM_JOINTS - 1];
    for (k, &(a, b)) in BONES.iter().enumerate() {
        out[k] = crate::geometry::dist3(pose[a], pose[b]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_order_matches_names_and_parents() {
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(j.name(), JOINT_NAMES[i]);
        }
        // Every bone is (parent, child) and every non-root joint appears once as a child.
        let mut children: Vec<usize> = BONES.iter().map(|&(_, c)| c).collect();
        children.sort();
        assert_eq!(children, (1..NUM_JOINTS).collect::<Vec<_>>());
        for &(p, c) in &BONES {
            assert_eq!(Joint::ALL[c].parent().map(Joint::index), Some(p));
        }
        assert_eq!(Joint::Pelvis.parent(), None);
    }

    #[test]
    fn body_parts_partition_the_joints() {
        let mut all: Vec<usize> = BodyPart::ALL.iter().flat_map(|p| p.joints()).collect();
        all.sort();
        assert_eq!(all, (0..NUM_JOINTS).collect::<Vec<_>>());
        assert_eq!(BodyPart::LeftLeg.joints(), [1, 2, 3]);
        assert_eq!(BodyPart::Trunk.joints(), [0, 7, 8]);
    }

    #[test]
    fn each_skeleton_is_a_tree_whose_parts_and_sides_follow_the_names() {
        for sk in Skeleton::ALL {
            let names = sk.joint_names();
            assert_eq!(names[ROOT], "pelvis");
            assert_eq!(Skeleton::from_name(sk.name()), Some(sk));
            // Parents come before children and every non-root joint is a child once.
            let mut seen = [false; NUM_JOINTS];
            seen[ROOT] = true;
            for &(p, c) in sk.bones() {
                assert!(seen[p] && !seen[c], "{sk}: bone ({p}, {c})");
                seen[c] = true;
            }
            assert!(seen.iter().all(|&s| s));
            let mut all: Vec<usize> = BodyPart::ALL
                .iter()
                .flat_map(|&p| sk.part_joints(p))
                .collect();
            all.sort();
            assert_eq!(all, (0..NUM_JOINTS).collect::<Vec<_>>());
            for part in BodyPart::ALL {
                let side = part.name().split('_').next().unwrap();
                for j in sk.part_joints(part) {
                    if part != BodyPart::Trunk {
                        assert!(
                            names[j].starts_with(side),
                            "{sk}: {} in {}",
                            names[j],
                            part.name()
                        );
                    }
                }
            }
            let [lh, rh, ls, rs] = sk.hips_and_shoulders();
            assert_eq!(
                [names[lh], names[rh], names[ls], names[rs]],
                ["left_hip", "right_hip", "left_shoulder", "right_shoulder"]
            );
        }
        assert_eq!(Skeleton::Skelmo.joint("spine3"), Some(7));
        // The conversion moves each named joint to its place and puts spine3 on the spine.
        let pose: Pose = std::array::from_fn(|j| [j as f64, 0.0, j as f64 * 0.1]);
        assert_eq!(Skeleton::Mrt.from_mrt(&pose), pose);
        let sk = Skeleton::Skelmo.from_mrt(&pose);
        for (j, name) in SKELMO_JOINT_NAMES.iter().enumerate() {
            match Skeleton::Mrt.joint(name) {
                Some(m) => assert_eq!(sk[j], pose[m], "{name}"),
                None => assert!((sk[j][0] - SPINE3_FRACTION * 7.0).abs() < 1e-12),
            }
        }
        assert_eq!(Skeleton::Mrt.joint("spine3"), None);
    }
}
