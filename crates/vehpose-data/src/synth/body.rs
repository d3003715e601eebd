//! The kinematic 15-joint body that turns a simulated root trajectory into poses.
//!
//! Every pedestrian gets a [`BodyParams`]: a height (1.5–1.95 m), segment lengths from
//! standard anthropometric ratios (Winter) with per-person jitter of the limb proportions,
//! and a walking style (stride, arm swing, elbow bend, trunk lean, sway). The simulation
//! records one [`BodySample`] per internal step (root position, body heading, signed
//! forward speed, gait phase, trunk twist); [`BodyParams::pose`] builds the joints of one
//! sample:
//!
//! - **Legs.** The gait phase φ (in strides) advances at `v / (2 · step_length(v))`; the
//!   step length grows with the square root of the speed. Each leg spends 60 % of the cycle
//!   in stance, where its foot moves backwards relative to the pelvis at exactly the walking
//!   speed (so the foot stays planted), and 40 % in swing, where it comes forward on a
//!   cosine profile with knee flexion and hip flexion for foot clearance. The right leg runs
//!   half a cycle behind the left. The pelvis height is set so that the lower ankle is at
//!   ankle height above the ground: the vertical pelvis bob (highest at mid-stance) emerges
//!   from the leg geometry. The pelvis shifts sideways over the stance foot while the legs
//!   tilt so that the feet do not slide.
//! - **Trunk and arms.** The spine leans forward a little more with speed, counter-rotates
//!   against the pelvis with the gait and turns towards where the pedestrian looks (the
//!   twist). The arms swing opposite to the legs of their side, the elbows bend more when the
//!   arm is forward and much more when jogging.
//! - **Standing.** At low speed the gait amplitudes fade out and a slow lateral weight shift
//!   (sway) with a slight trunk roll takes over.
//! - **Backwards.** A negative forward speed (stepping back while facing the road) runs the
//!   gait cycle backwards.
//!
//! Each joint is its parent plus a fixed-length segment times a unit vector (a rotation of a
//! fixed local vector), so every bone length is exactly constant over time; measurement
//! noise is added afterwards by the caller.

use crate::skeleton::{NUM_JOINTS, Pose};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{PI, TAU};

/// Fraction of the gait cycle a foot spends on the ground.
const STANCE: f64 = 0.6;
/// Speed (m/s) at which the nominal step length `step_coef · height` is reached.
const NOMINAL_SPEED: f64 = 1.3;
/// Speed (m/s) above which the gait amplitudes are full.
const FULL_GAIT_SPEED: f64 = 0.6;

/// One recorded kinematic state of a pedestrian, in the street frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct BodySample {
    /// Root position on the ground plane (street frame).
    pub x: f64,
    pub y: f64,
    /// Body heading (where the pelvis faces), radians, street frame.
    pub heading: f64,
    /// Speed along the heading (negative when stepping back), m/s.
    pub v_fwd: f64,
    /// Gait phase in strides (unwrapped).
    pub phase: f64,
    /// Trunk yaw relative to the pelvis (looking around), radians.
    pub twist: f64,
}

impl BodySample {
    /// Linear interpolation (heading along the shorter arc).
    pub fn lerp(&self, o: &BodySample, w: f64) -> BodySample {
        if w == 0.0 {
            return *self;
        }
        BodySample {
            x: self.x + (o.x - self.x) * w,
            y: self.y + (o.y - self.y) * w,
            heading: crate::geometry::lerp_angle(self.heading, o.heading, w),
            v_fwd: self.v_fwd + (o.v_fwd - self.v_fwd) * w,
            phase: self.phase + (o.phase - self.phase) * w,
            twist: self.twist + (o.twist - self.twist) * w,
        }
    }
}

/// Per-person body dimensions and walking style.
#[derive(Clone, Debug)]
pub(crate) struct BodyParams {
    pub height: f64,
    ankle_h: f64,
    shank: f64,
    thigh: f64,
    hip_half: f64,
    hip_drop: f64,
    spine: f64,
    neck_head: f64,
    shoulder_half: f64,
    shoulder_drop: f64,
    upper_arm: f64,
    forearm: f64,
    /// Step length at the nominal speed, as a fraction of the height.
    step_coef: f64,
    arm_gain: f64,
    elbow_base: f64,
    /// sin and cos of the arm abduction, sin of the hip abduction.
    arm_abduct_sc: (f64, f64),
    hip_abduct_sin: f64,
    lean_base: f64,
    lean_speed: f64,
    knee_swing: f64,
    head_pitch: f64,
    pelvis_shift: f64,
    sway_amp: f64,
    sway_freq: f64,
    sway_phase: f64,
}

fn clamp_normal<R: Rng>(rng: &mut R, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    let n = Normal::new(mean, sd).expect("valid normal");
    n.sample(rng).clamp(lo, hi)
}

impl BodyParams {
    /// A random adult: height N(1.72, 0.09) clipped to 1.5–1.95 m, Winter's segment ratios
    /// with ±3 % leg-to-torso and ±2 % per-segment jitter, and a random walking style.
    pub fn random<R: Rng>(rng: &mut R) -> Self {
        let h = clamp_normal(rng, 1.72, 0.09, 1.5, 1.95);
        let leg = clamp_normal(rng, 1.0, 0.03, 0.92, 1.08);
        let mut j = || clamp_normal(rng, 1.0, 0.02, 0.95, 1.05);
        let (ankle_h, shank, thigh) = (
            0.045 * h * j(),
            0.246 * h * leg * j(),
            0.245 * h * leg * j(),
        );
        let (hip_half, hip_drop) = (0.052 * h * j(), 0.025 * h);
        let (spine, neck_head) = (0.27 * h * j(), 0.17 * h * j());
        let (shoulder_half, shoulder_drop) = (0.112 * h * j(), 0.015 * h);
        let (upper_arm, forearm) = (0.186 * h * j(), 0.150 * h * j());
        BodyParams {
            height: h,
            ankle_h,
            shank,
            thigh,
            hip_half,
            hip_drop,
            spine,
            neck_head,
            shoulder_half,
            shoulder_drop,
            upper_arm,
            forearm,
            step_coef: rng.random_range(0.37..0.45),
            arm_gain: rng.random_range(0.5..1.1),
            elbow_base: rng.random_range(0.15..0.45),
            arm_abduct_sc: rng.random_range(0.06f64..0.14).sin_cos(),
            hip_abduct_sin: rng.random_range(0.02f64..0.06).sin(),
            lean_base: rng.random_range(0.0..0.08),
            lean_speed: rng.random_range(0.02..0.05),
            knee_swing: rng.random_range(0.9..1.15),
            head_pitch: rng.random_range(0.0..0.2),
            pelvis_shift: rng.random_range(0.01..0.025),
            sway_amp: rng.random_range(0.004..0.018),
            sway_freq: rng.random_range(0.15..0.35),
            sway_phase: rng.random_range(0.0..TAU),
        }
    }

    /// Length of one step (half a stride) at speed `v` (m/s): `step_coef · height ·
    /// sqrt(|v| / 1.3)`, the square-root law of gait studies, capped at 1.8× nominal speed.
    pub fn step_length(&self, v: f64) -> f64 {
        let r = (v.abs() / NOMINAL_SPEED).min(1.8);
        self.step_coef * self.height * r.sqrt()
    }

    /// Gait phase rate (strides per second, signed) at forward speed `v`.
    pub fn phase_rate(&self, v: f64) -> f64 {
        let s = self.step_length(v);
        if s < 1e-9 { 0.0 } else { v / (2.0 * s) }
    }

    /// Upper bounds of the horizontal extent of the body around its root, along the heading
    /// (`.0`) and across it (`.1`), at speed `v`; used by the simulation's no-collision
    /// guarantee. Checked against the real joints in this module's tests.
    pub fn reach(&self, v: f64) -> (f64, f64) {
        (
            0.19 * self.height + 0.33 * self.step_length(v),
            0.26 * self.height,
        )
    }

    /// The 15 joints of sample `st` at sim time `t` (for the idle sway), in the world frame
    /// given by the street's rotation (`cos_yaw`, `sin_yaw`) and offset `origin` (the world
    /// position of the street-frame origin, z = ground height).
    pub fn pose(
        &self,
        st: &BodySample,
        t: f64,
        cos_yaw: f64,
        sin_yaw: f64,
        origin: [f64; 3],
        out: &mut Pose,
    ) {
        let g = self.gait(st, t);
        let legs = self.legs(st.phase, &g);
        let root_z = self.ankle_h + legs.drop[0].max(legs.drop[1]);
        let (trunk, head) = self.trunk_rotations(st, &g);

        // Body frame (x forward, y left, z up) relative to the street-frame root.
        let mut b = [[0.0f64; 3]; NUM_JOINTS];
        let root = [0.0, g.e, root_z];
        b[0] = root;
        for (k, (hip, knee, ankle)) in [(1usize, 2usize, 3usize), (4, 5, 6)]
            .into_iter()
            .enumerate()
        {
            let side = if k == 0 { 1.0 } else { -1.0 };
            b[hip] = add(root, [0.0, side * self.hip_half, -self.hip_drop]);
            b[knee] = add(b[hip], scale(legs.leg_dir[k], self.thigh));
            b[ankle] = add(b[knee], scale(legs.shank_dir[k], self.shank));
        }
        b[7] = add(root, trunk.apply([0.0, 0.0, self.spine]));
        b[8] = add(b[7], head.apply([0.0, 0.0, self.neck_head]));
        self.place_arms(&mut b, &trunk, &legs.theta, g.jog);
        to_world(st, &b, cos_yaw, sin_yaw, origin, out);
    }

    /// The gait quantities of sample `st` at time `t` that legs, trunk and arms share.
    fn gait(&self, st: &BodySample, t: f64) -> Gait {
        let sp = st.v_fwd.abs();
        let amp = (sp / FULL_GAIT_SPEED).min(1.0);
        let s = self.step_length(sp);
        let s_rel = s / (self.step_coef * self.height);
        let jog = ((sp - 1.8) / 0.6).clamp(0.0, 1.0);
        // Lateral pelvis shift: over the stance foot while walking, slow sway while standing.
        let sway = (TAU * self.sway_freq * t + self.sway_phase).sin();
        let e = self.pelvis_shift * amp * (TAU * (st.phase - STANCE / 2.0)).cos()
            + (1.0 - amp) * self.sway_amp * sway;
        Gait {
            sp,
            amp,
            s,
            s_rel,
            jog,
            sway,
            e,
        }
    }

    /// Both legs at gait phase `phase` (the right half a cycle behind): hip pitch θ (forward
    /// positive), knee flexion κ and abduction give the thigh and shank directions.
    fn legs(&self, phase: f64, g: &Gait) -> Legs {
        let (amp, s, s_rel, e) = (g.amp, g.s, g.s_rel, g.e);
        let leg = self.thigh + self.shank;
        let sg0 = self.hip_abduct_sin;
        let mut legs = Legs {
            theta: [0.0; 2],
            leg_dir: [[0.0; 3]; 2],
            shank_dir: [[0.0; 3]; 2],
            drop: [0.0; 2],
        };
        for (k, off) in [0.0, 0.5].into_iter().enumerate() {
            let u = phase + off;
            let u = u - u.floor();
            let (d, kappa, extra) = if u < STANCE {
                let d = s * (STANCE - 2.0 * u);
                (d, 0.15 * amp * (PI * u / STANCE).sin(), 0.0)
            } else {
                let w = (u - STANCE) / (1.0 - STANCE);
                let d = -STANCE * s + STANCE * s * (1.0 - (PI * w).cos());
                let kappa = self.knee_swing * s_rel.min(1.3) * (PI * w).sin();
                (d, kappa, 0.5 * kappa)
            };
            let th = (d / leg).clamp(-0.9, 0.9).asin();
            legs.theta[k] = th;
            let th = th + extra;
            // Left leg (k = 0) tilts outwards to +y; right to −y. The tilt compensates the
            // pelvis shift e so the feet stay in place laterally.
            let side = if k == 0 { 1.0 } else { -1.0 };
            let sg = (sg0 - side * e / leg).clamp(-0.5, 0.5);
            let cg = (1.0 - sg * sg).sqrt();
            let (st1, ct1) = th.sin_cos();
            let (st2, ct2) = (th - kappa).sin_cos();
            legs.leg_dir[k] = [st1 * cg, side * sg, -ct1 * cg];
            legs.shank_dir[k] = [st2 * cg, side * sg, -ct2 * cg];
            legs.drop[k] = self.hip_drop + cg * (self.thigh * ct1 + self.shank * ct2);
        }
        legs
    }

    /// The trunk's and the head's rotations: yaw τ (look + gait counter-rotation), then
    /// forward lean λ (the head pitched a little more), slight roll with the sway.
    fn trunk_rotations(&self, st: &BodySample, g: &Gait) -> (Rot, Rot) {
        let (sp, amp, s_rel, jog) = (g.sp, g.amp, g.s_rel, g.jog);
        let tau = st.twist + 0.07 * amp * s_rel.min(1.3) * (TAU * st.phase).cos();
        let lean = if st.v_fwd >= 0.0 {
            self.lean_base + self.lean_speed * sp + 0.06 * jog
        } else {
            0.5 * self.lean_base
        };
        let roll = (1.0 - amp) * 0.01 * g.sway;
        let yaw_sc = tau.sin_cos();
        // |roll| ≤ 0.01: the series are exact to 1e-15, so the rotation stays orthonormal.
        let roll_sc = (
            roll - roll.powi(3) / 6.0,
            1.0 - roll * roll / 2.0 + roll.powi(4) / 24.0,
        );
        let trunk = Rot::new(yaw_sc, lean.sin_cos(), roll_sc);
        let head = Rot::new(yaw_sc, (lean + self.head_pitch).sin_cos(), roll_sc);
        (trunk, head)
    }

    /// The shoulders, elbows and wrists in the body frame `b` (neck at `b[7]`): each arm
    /// swings with the opposite leg's hip pitch `theta`, elbows bending more forward and
    /// when jogging.
    fn place_arms(&self, b: &mut Pose, trunk: &Rot, theta: &[f64; 2], jog: f64) {
        let (sa, ca) = self.arm_abduct_sc;
        for (k, (sh, el, wr)) in [(9usize, 10usize, 11usize), (12, 13, 14)]
            .into_iter()
            .enumerate()
        {
            let side = if k == 0 { 1.0 } else { -1.0 };
            // The left arm swings with the right leg and vice versa.
            let alpha = self.arm_gain * theta[1 - k];
            let eps = self.elbow_base + 0.4 * alpha.max(0.0) + 0.9 * jog;
            let (s1, c1) = alpha.sin_cos();
            let (s2, c2) = (alpha + eps).sin_cos();
            b[sh] = add(
                b[7],
                trunk.apply([0.0, side * self.shoulder_half, -self.shoulder_drop]),
            );
            b[el] = add(
                b[sh],
                trunk.apply(scale([s1 * ca, side * sa, -c1 * ca], self.upper_arm)),
            );
            b[wr] = add(
                b[el],
                trunk.apply(scale([s2 * ca, side * sa, -c2 * ca], self.forearm)),
            );
        }
    }
}

/// The gait quantities of one sample shared by the legs, trunk and arms.
struct Gait {
    /// Speed (m/s, unsigned) and gait amplitude (0 standing … 1 from [`FULL_GAIT_SPEED`]).
    sp: f64,
    amp: f64,
    /// Step length (m), and relative to the nominal one.
    s: f64,
    s_rel: f64,
    /// How much of a jog (0 up to 1.8 m/s … 1 from 2.4 m/s).
    jog: f64,
    /// The idle sway (−1 … 1) and the lateral pelvis shift (m).
    sway: f64,
    e: f64,
}

/// Both legs (left, right) in the body frame: hip pitch, thigh and shank directions, and
/// the height of the hip joint above the ankle.
struct Legs {
    theta: [f64; 2],
    leg_dir: [[f64; 3]; 2],
    shank_dir: [[f64; 3]; 2],
    drop: [f64; 2],
}

/// Body frame `b` → world `out`: rotated by the sample's heading and the street's yaw,
/// translated to the world position of the root (heights above `origin`'s z).
fn to_world(
    st: &BodySample,
    b: &Pose,
    cos_yaw: f64,
    sin_yaw: f64,
    origin: [f64; 3],
    out: &mut Pose,
) {
    let (sh, ch) = st.heading.sin_cos();
    let (sw, cw) = (sin_yaw * ch + cos_yaw * sh, cos_yaw * ch - sin_yaw * sh);
    let rx = origin[0] + cos_yaw * st.x - sin_yaw * st.y;
    let ry = origin[1] + sin_yaw * st.x + cos_yaw * st.y;
    for (o, p) in out.iter_mut().zip(b.iter()) {
        *o = [
            rx + cw * p[0] - sw * p[1],
            ry + sw * p[0] + cw * p[1],
            origin[2] + p[2],
        ];
    }
}

/// A rotation R_z(yaw) · R_y(pitch) · R_x(roll) (pitch tilts +z towards +x).
struct Rot {
    m: [[f64; 3]; 3],
}

impl Rot {
    /// From the (sin, cos) of each angle.
    fn new((sy, cy): (f64, f64), (sp, cp): (f64, f64), (sr, cr): (f64, f64)) -> Self {
        Rot {
            m: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
        }
    }

    #[inline]
    fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
    }
}

#[inline]
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::bone_lengths;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn pose_of(b: &BodyParams, st: &BodySample, t: f64) -> Pose {
        let mut p = [[0.0; 3]; NUM_JOINTS];
        b.pose(st, t, 1.0, 0.0, [0.0; 3], &mut p);
        p
    }

    #[test]
    fn bones_are_rigid_and_feet_on_ground() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let b = BodyParams::random(&mut rng);
            let st0 = BodySample::default();
            let ref_len = bone_lengths(&pose_of(&b, &st0, 0.0));
            for i in 0..400 {
                let st = BodySample {
                    x: 1.0,
                    y: -2.0,
                    heading: i as f64 * 0.1,
                    v_fwd: -1.0 + (i % 40) as f64 * 0.08,
                    phase: i as f64 * 0.037,
                    twist: ((i % 9) as f64 - 4.0) * 0.1,
                };
                let p = pose_of(&b, &st, i as f64 * 0.02);
                let l = bone_lengths(&p);
                for k in 0..l.len() {
                    assert!((l[k] - ref_len[k]).abs() < 1e-9, "bone {k}");
                }
                let lowest = p[3][2].min(p[6][2]);
                assert!((lowest - b.ankle_h).abs() < 1e-9);
                assert!(p[8][2] > p[7][2] && p[7][2] > p[0][2]);
            }
            // Standing height close to the body height.
            let p = pose_of(&b, &st0, 0.0);
            assert!(
                (p[8][2] - b.height).abs() < 0.08 * b.height,
                "{} vs {}",
                p[8][2],
                b.height
            );
        }
    }

    #[test]
    fn reach_bounds_the_joints() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let b = BodyParams::random(&mut rng);
            for i in 0..600 {
                let v = -1.2 + (i % 60) as f64 * 0.06;
                let st = BodySample {
                    v_fwd: v,
                    phase: i as f64 * 0.0173,
                    twist: ((i % 11) as f64 - 5.0) * 0.09,
                    ..Default::default()
                };
                let p = pose_of(&b, &st, i as f64 * 0.37);
                let (long, lat) = b.reach(v);
                for j in p.iter() {
                    worst = worst.max(j[0].abs() / long).max(j[1].abs() / lat);
                    assert!(j[0].abs() <= long, "long {} > {long} at v {v}", j[0]);
                    assert!(j[1].abs() <= lat, "lat {} > {lat}", j[1]);
                }
            }
        }
        assert!(worst > 0.8, "reach is too loose: {worst}");
    }

    #[test]
    fn stance_foot_stays_planted() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let b = BodyParams::random(&mut rng);
        let v = 1.3;
        let dt = 0.01;
        let rate = b.phase_rate(v);
        // Left foot world x over the middle of its stance (phase 0.1 .. 0.5).
        let mut xs = vec![];
        let mut ph: f64 = 0.1;
        let mut x = 0.0;
        while ph < 0.5 {
            let st = BodySample {
                x,
                v_fwd: v,
                phase: ph,
                ..Default::default()
            };
            xs.push(pose_of(&b, &st, 0.0)[3][0]);
            ph += rate * dt;
            x += v * dt;
        }
        let spread = xs.iter().cloned().fold(f64::MIN, f64::max)
            - xs.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread < 0.08, "foot slides {spread} m");
    }
}
