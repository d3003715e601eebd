//! The 15-joint skeleton of SPEC §1 (the MRT/TBIFormer joint order) and its 5 body parts,
//! the grouping used by the Temporal Body Partition Module (paper §3.2, TBIFormer).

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
}
