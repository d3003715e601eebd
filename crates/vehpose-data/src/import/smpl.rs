//! The SMPL 24-joint layout (Waymo-3DSkelMo, most SMPL/SMPL-X fitting outputs) → the 15
//! joints of either skeleton ([`smpl24_to`]): Waymo-3DSkelMo's own
//! ([`Skeleton::Skelmo`], the authors' keep-and-reorder, [`super::skelmo::SMPL_OF_SKELMO`])
//! or the SPEC §1 one, as follows.
//!
//! SMPL joints: 0 pelvis, 1 left hip, 2 right hip, 3 spine1, 4 left knee, 5 right knee,
//! 6 spine2, 7 left ankle, 8 right ankle, 9 spine3, 10 left foot, 11 right foot, 12 neck,
//! 13 left collar, 14 right collar, 15 head, 16 left shoulder, 17 right shoulder,
//! 18 left elbow, 19 right elbow, 20 left wrist, 21 right wrist, 22 left hand, 23 right hand.
//!
//! | ours | SMPL |
//! | --- | --- |
//! | 0 pelvis | 0 pelvis |
//! | 1 left hip, 2 left knee, 3 left ankle | 1, 4, 7 |
//! | 4 right hip, 5 right knee, 6 right ankle | 2, 5, 8 |
//! | 7 neck | 12 neck |
//! | 8 head top | 15 head + [`SmplOptions::head_top_extension`] × (15 head − 12 neck) |
//! | 9 left shoulder, 10 left elbow, 11 left wrist | 16, 18, 20 |
//! | 12 right shoulder, 13 right elbow, 14 right wrist | 17, 19, 21 |
//!
//! SMPL's head joint sits at the base of the skull, not at the top of the head as our
//! joint 8 does; the head top is extrapolated along the neck→head direction (default 1.0 ×
//! the neck–head distance, ≈ 10 cm: the head joint to the crown in the SMPL mean shape is
//! about the same as the neck to the head joint). Set it to 0 to use SMPL's head joint as
//! is. Spine joints, feet, collars and hands are dropped. Coordinates are passed through
//! unchanged (convert y-up SMPL output with [`y_up_to_z_up`](super::y_up_to_z_up) first,
//! and put it into the Waymo world frame before writing the native format).

use crate::skeleton::{Pose, Skeleton};

/// Number of SMPL body joints.
pub const SMPL_JOINTS: usize = 24;

/// SMPL joint of each of our joints (the head top is extrapolated, see the module docs).
pub const SMPL_OF_OURS: [usize; 15] = [0, 1, 4, 7, 2, 5, 8, 12, 15, 16, 18, 20, 17, 19, 21];

/// SMPL's neck and head joints.
const NECK: usize = 12;
const HEAD: usize = 15;

/// Options of the conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmplOptions {
    /// Head top = head + this × (head − neck); 0 keeps SMPL's head joint.
    pub head_top_extension: f64,
}

impl Default for SmplOptions {
    fn default() -> Self {
        SmplOptions {
            head_top_extension: 1.0,
        }
    }
}

/// Converts one SMPL 24-joint pose to our 15 joints.
pub fn smpl24_to_pose(joints: &[[f64; 3]; SMPL_JOINTS], opts: &SmplOptions) -> Pose {
    let mut pose: Pose = std::array::from_fn(|k| joints[SMPL_OF_OURS[k]]);
    let (n, h) = (joints[NECK], joints[HEAD]);
    pose[8] = std::array::from_fn(|a| h[a] + opts.head_top_extension * (h[a] - n[a]));
    pose
}

/// One SMPL 24-joint pose in `skeleton`'s 15 joints (`opts` only matters for the SPEC §1
/// skeleton's head top).
pub fn smpl24_to(skeleton: Skeleton, joints: &[[f64; 3]; SMPL_JOINTS], opts: &SmplOptions) -> Pose {
    match skeleton {
        Skeleton::Mrt => smpl24_to_pose(joints, opts),
        Skeleton::Skelmo => super::skelmo::skelmo_pose(joints),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::JOINT_NAMES;

    #[test]
    fn maps_named_joints_and_extrapolates_the_head_top() {
        let mut j = [[0.0; 3]; SMPL_JOINTS];
        for (k, p) in j.iter_mut().enumerate() {
            *p = [k as f64, 0.0, 0.0];
        }
        j[NECK] = [0.0, 0.0, 1.5];
        j[HEAD] = [0.0, 0.0, 1.6];
        let p = smpl24_to_pose(&j, &SmplOptions::default());
        assert_eq!(JOINT_NAMES[3], "left_ankle");
        assert_eq!(p[3], [7.0, 0.0, 0.0]);
        assert_eq!(JOINT_NAMES[13], "right_elbow");
        assert_eq!(p[13], [19.0, 0.0, 0.0]);
        assert_eq!(p[7], [0.0, 0.0, 1.5]);
        assert!((p[8][2] - 1.7).abs() < 1e-12);
        let p = smpl24_to_pose(
            &j,
            &SmplOptions {
                head_top_extension: 0.0,
            },
        );
        assert_eq!(p[8], [0.0, 0.0, 1.6]);
        // Both skeletons from one SMPL pose: every shared joint name lands on the same SMPL
        // joint.
        let mrt = smpl24_to(Skeleton::Mrt, &j, &SmplOptions::default());
        let skelmo = smpl24_to(Skeleton::Skelmo, &j, &SmplOptions::default());
        for (k, name) in Skeleton::Skelmo.joint_names().iter().enumerate() {
            match Skeleton::Mrt.joint(name) {
                Some(m) => assert_eq!(skelmo[k], mrt[m], "{name}"),
                None => assert_eq!(skelmo[k], j[9], "spine3 is SMPL joint 9"),
            }
        }
    }
}
