//! What the network sees of a sample, beyond the paper's form: the frame of the inputs, the
//! form of the vehicle features, and their standardisation. Each switch keeps the paper's
//! behaviour as its default, so a run written before they existed means what it meant.
//!
//! Why they exist (measured on the demo's synthetic samples, issue 13): the paper's vehicle
//! encoder sees only the DCT of the corners' frame-to-frame displacements. 61 % of the
//! vehicles selected near a pedestrian stand still at the last observed frame (queued or
//! yielding at a crossing), so their tokens are zero whatever the sample, and a moving
//! vehicle's tokens say how fast it goes but not where it is: where a vehicle is relative to
//! the pedestrian reaches the paper's network only through the ten TRPE distance buckets.
//! [`VehicleInput::Relative`] gives the encoder the vehicle's position relative to the
//! pedestrians over each token window. [`InputFrame::Facing`] turns every sample so that
//! its pedestrians face +x: the network then knows which way a standing pedestrian will
//! walk off (its displacement-only input cannot tell) and need not learn rotation
//! invariance from the augmentation. [`InputScale`] divides each input channel by its RMS
//! over the training set, so metre-sized positions and millimetre-sized displacement
//! coefficients reach the first layers at comparable sizes.

use serde::{Deserialize, Serialize};
use vehpose_data::skeleton::{NUM_JOINTS, ROOT, Skeleton};

use crate::error::ConfigError;

/// The frame in which the network sees a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputFrame {
    /// The normalised sample as the paper has it: translated so that the group's mean root
    /// at the last observed frame is the origin, axes of the world.
    #[default]
    Sample,
    /// The sample additionally turned about the vertical axis through its origin so that the
    /// pedestrians' mean facing direction at the last observed frame ([`facing_yaw`]) is +x;
    /// forecasts are turned back, so outputs and metrics stay in the sample frame.
    Facing,
    /// Turned so that the pedestrians' direction of travel over the last quarter of the
    /// observed window ([`travel_yaw`]) is +x; not turned (the sample frame) when they move
    /// less than [`TRAVEL_MIN_M`] in it. The body alone misleads on real tracks: 22 % of
    /// the moving pedestrians of lifted real logs face more than 90° away from where they
    /// walk (issue 29), where the synthetic ones always face their way; and a standing
    /// body's facing tells a network trained on the synthetic street, whose waiting
    /// pedestrians mostly walk off, which way to send it, where real ones mostly stay.
    Travel,
    /// Turned as [`InputFrame::Facing`] when the pedestrians move at least [`TRAVEL_MIN_M`]
    /// over the last quarter of the observed window, not turned when they stand
    /// ([`moving_facing_yaw`]): where the lifted bodies of real logs face their travel, the
    /// body's facing is the steadier direction of the two; and a standing body's facing
    /// does not send the forecast off where a real pedestrian mostly stays (issue 29).
    FacingMoving,
}

impl InputFrame {
    /// Whether the network sees the sample turned (and its forecasts are turned back).
    pub fn turns(self) -> bool {
        self != InputFrame::Sample
    }
}

/// The least horizontal distance (m) the group's mean root travels over the last quarter
/// of the observed window (0.5 s in every protocol) for [`InputFrame::Travel`] to take
/// its direction: 0.15 m is 0.3 m/s, below the slowest walk and above the sway of a
/// standing body.
pub const TRAVEL_MIN_M: f64 = 0.15;

/// The features the vehicle encoder (and the `vehicle-center` pseudo part) gets per token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleInput {
    /// The paper's: DCT over time of the corner displacements, each corner group's mean,
    /// cut into the same `L` windows of `kernel` coefficients as the pedestrians'
    /// (`3·kernel` features). Carries speed and manoeuvre, not position.
    #[default]
    Paper,
    /// The corner group's mean position relative to the group's mean pedestrian root at the
    /// same frame, at each of the `kernel + 1` frames of token window `l` (the window TRPE
    /// measures, `3·(kernel + 1)` features): where the vehicle is relative to the
    /// pedestrians, and from the differences how it moves relative to them.
    Relative,
    /// [`VehicleInput::Relative`]'s positions and, at every frame, the relative velocity
    /// (per frame) and, at constant velocities, the time (frames, within `3·T_out`) and
    /// distance of the horizontal closest approach and the closing speed
    /// (`9·(kernel + 1)` features). A crossing pedestrian's decision is a gap: the time until
    /// a vehicle arrives, a ratio of distance and speed that a small network learns slowly
    /// from positions alone. Measured on the demo's busy-street scenes (one seed, 2
    /// front/back groups): JPE at 1.0 s 224 mm against 193 mm with `relative` and 4 groups,
    /// so it is not the demo's choice.
    Approach,
}

impl VehicleInput {
    /// Values per row of the feature sequence: xyz per DCT coefficient (paper) or per frame
    /// (relative); 9 per frame (approach).
    pub fn channels(self) -> usize {
        match self {
            VehicleInput::Paper | VehicleInput::Relative => 3,
            VehicleInput::Approach => 9,
        }
    }

    /// Rows of the feature sequence one token spans: `kernel` coefficients, or the
    /// `kernel + 1` frames of a TRPE window.
    pub fn window_rows(self, kernel: usize) -> usize {
        match self {
            VehicleInput::Paper => kernel,
            VehicleInput::Relative | VehicleInput::Approach => kernel + 1,
        }
    }

    /// Features per vehicle token for sub-sequences of `kernel`.
    pub fn features(self, kernel: usize) -> usize {
        self.channels() * self.window_rows(kernel)
    }

    /// Rows of [`InputScale::vehicle`]: one per DCT coefficient (paper), one for the
    /// positions (relative), one per group of 3 channels (approach).
    pub fn scale_rows(self, n_in: usize) -> usize {
        match self {
            VehicleInput::Paper => n_in,
            VehicleInput::Relative => 1,
            VehicleInput::Approach => 3,
        }
    }

    /// The scale row and axis of channel `c` of sequence row `r`.
    pub fn scale_slot(self, r: usize, c: usize) -> (usize, usize) {
        match self {
            VehicleInput::Paper => (r, c),
            VehicleInput::Relative => (0, c),
            VehicleInput::Approach => (c / 3, c % 3),
        }
    }
}

/// Per-channel scales of the network's inputs, fitted on a run's training split
/// ([`InputScaleFit`]) and saved in its configuration: every input is divided by the RMS of
/// its channel (no centring, so zero keeps meaning "no motion" and "at the pedestrian").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputScale {
    /// RMS of the pedestrians' displacement DCT coefficients per kept coefficient and axis
    /// (pooled over joints): `[n_in][x, y, z]`.
    pub pedestrian: Vec<[f64; 3]>,
    /// RMS of the last observed displacements (the decoder's query input) per axis.
    pub query: [f64; 3],
    /// RMS of the vehicle features per scale row and axis ([`VehicleInput::scale_rows`]):
    /// `[n_in][3]` (paper form, per DCT coefficient), `[1][3]` (relative positions),
    /// `[3][3]` (approach: positions, velocities, closest approach).
    pub vehicle: Vec<[f64; 3]>,
}

/// A channel whose RMS is below this is constant zero (e.g. the vertical displacement of a
/// box on flat ground); it is left unscaled.
const SCALE_FLOOR: f64 = 1e-9;

fn inv(rms: f64) -> f64 {
    if rms > SCALE_FLOOR { 1.0 / rms } else { 1.0 }
}

impl InputScale {
    /// Multipliers `1 / RMS` of the pedestrian coefficient `k`, axis `a`.
    pub fn pedestrian_factor(&self, k: usize, a: usize) -> f64 {
        inv(self.pedestrian[k][a])
    }

    /// Multiplier of the query displacement axis `a`.
    pub fn query_factor(&self, a: usize) -> f64 {
        inv(self.query[a])
    }

    /// Multiplier of vehicle scale row `k`, axis `a` ([`VehicleInput::scale_slot`]).
    pub fn vehicle_factor(&self, k: usize, a: usize) -> f64 {
        self.vehicle.get(k).map_or(1.0, |r| inv(r[a]))
    }

    /// Checks the shape against a network with `n_in` kept coefficients and `input`.
    pub fn validate(&self, n_in: usize, input: VehicleInput) -> Result<(), ConfigError> {
        let rows = input.scale_rows(n_in);
        if self.pedestrian.len() != n_in || self.vehicle.len() != rows {
            return Err(ConfigError::new(
                "input_scale",
                format!(
                    "has {} pedestrian and {} vehicle rows, the network needs {n_in} and {rows}",
                    self.pedestrian.len(),
                    self.vehicle.len()
                ),
            ));
        }
        let all = self
            .pedestrian
            .iter()
            .chain(&self.vehicle)
            .chain(std::iter::once(&self.query))
            .flatten();
        if let Some(v) = all.into_iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(ConfigError::new(
                "input_scale",
                format!("holds {v}: scales are finite and not negative"),
            ));
        }
        Ok(())
    }
}

/// Sums of squares per channel, accumulated over training samples, then turned into an
/// [`InputScale`].
#[derive(Debug, Clone)]
pub struct InputScaleFit {
    input: VehicleInput,
    ped: Vec<[f64; 3]>,
    ped_n: f64,
    query: [f64; 3],
    query_n: f64,
    veh: Vec<[f64; 3]>,
    veh_n: Vec<f64>,
}

impl InputScaleFit {
    /// An empty fit for `n_in` coefficients and the vehicle input form.
    pub fn new(n_in: usize, input: VehicleInput) -> Self {
        let rows = input.scale_rows(n_in);
        Self {
            input,
            ped: vec![[0.0; 3]; n_in],
            ped_n: 0.0,
            query: [0.0; 3],
            query_n: 0.0,
            veh: vec![[0.0; 3]; rows],
            veh_n: vec![0.0; rows],
        }
    }

    /// Adds one pedestrian's coefficients `[n_in, 45]`.
    pub fn add_pedestrian(&mut self, coef: &[f64]) {
        for (k, row) in self.ped.iter_mut().enumerate() {
            for j in 0..NUM_JOINTS {
                for (a, s) in row.iter_mut().enumerate() {
                    *s += coef[k * NUM_JOINTS * 3 + j * 3 + a].powi(2);
                }
            }
        }
        self.ped_n += NUM_JOINTS as f64;
    }

    /// Adds one query displacement `[x, y, z]` per joint (`[kernel, 45]` values).
    pub fn add_query(&mut self, disp: &[f64]) {
        for xyz in disp.chunks_exact(3) {
            for (s, v) in self.query.iter_mut().zip(xyz) {
                *s += v * v;
            }
            self.query_n += 1.0;
        }
    }

    /// Adds a vehicle feature sequence `[rows, channels]` (paper: coefficients; relative
    /// and approach: frames, pooled).
    pub fn add_vehicle(&mut self, seq: &[f64]) {
        let ch = self.input.channels();
        for (r, row) in seq.chunks_exact(ch).enumerate() {
            for (c, v) in row.iter().enumerate() {
                let (k, a) = self.input.scale_slot(r, c);
                self.veh[k][a] += v * v;
                if a == 0 {
                    self.veh_n[k] += 1.0;
                }
            }
        }
    }

    /// The RMS scales.
    pub fn finish(&self) -> InputScale {
        let rms = |s: &[f64; 3], n: f64| s.map(|v| if n > 0.0 { (v / n).sqrt() } else { 0.0 });
        InputScale {
            pedestrian: self.ped.iter().map(|s| rms(s, self.ped_n)).collect(),
            query: rms(&self.query, self.query_n),
            vehicle: self
                .veh
                .iter()
                .zip(&self.veh_n)
                .map(|(s, &n)| rms(s, n))
                .collect(),
        }
    }
}

/// The yaw (radians, counter-clockwise from +x) of the mean horizontal facing direction of
/// the pedestrians of one sample at its last observed frame. A pedestrian's facing is the
/// forward normal of the sum of its hip and shoulder lines (left minus right, crossed with
/// z up); the mean of the unit facings is used, or the first pedestrian's when they cancel
/// out; 0 when no skeleton gives a direction (degenerate input).
///
/// `poses` is `[P, T_in, 15, 3]` in `skeleton`'s joint order.
pub fn facing_yaw(poses: &[f32], persons: usize, t_in: usize, skeleton: Skeleton) -> f64 {
    let [left_hip, right_hip, left_shoulder, right_shoulder] = skeleton.hips_and_shoulders();
    let j3 = NUM_JOINTS * 3;
    let facing = |p: usize| -> Option<[f64; 2]> {
        let o = (p * t_in + t_in - 1) * j3;
        let at = |j: usize, a: usize| poses[o + j * 3 + a] as f64;
        let across = |a: usize| {
            at(left_hip, a) - at(right_hip, a) + at(left_shoulder, a) - at(right_shoulder, a)
        };
        let (ax, ay) = (across(0), across(1));
        let (fx, fy) = (ay, -ax);
        let n = fx.hypot(fy);
        (n > 1e-6).then(|| [fx / n, fy / n])
    };
    let units: Vec<[f64; 2]> = (0..persons).filter_map(facing).collect();
    let Some(first) = units.first().copied() else {
        return 0.0;
    };
    let sum = units
        .iter()
        .fold([0.0, 0.0], |s, u| [s[0] + u[0], s[1] + u[1]]);
    let d = if sum[0].hypot(sum[1]) > 0.25 * units.len() as f64 {
        sum
    } else {
        first
    };
    d[1].atan2(d[0])
}

/// The frames the travel direction and the velocity prior look back over: the last quarter
/// of the observed window (5 frames at 10 Hz, 12 at 25 fps), at least one.
pub fn lookback(t_in: usize) -> usize {
    (t_in / 4).clamp(1, t_in - 1)
}

/// The horizontal displacement of the group's mean root over the last [`lookback`] frames
/// of `[P, T_in, 15, 3]` poses.
fn mean_root_travel(poses: &[f32], persons: usize, t_in: usize) -> [f64; 2] {
    let j3 = NUM_JOINTS * 3;
    let from = t_in - 1 - lookback(t_in);
    let mut d = [0.0; 2];
    for p in 0..persons {
        let at = |t: usize, a: usize| poses[(p * t_in + t) * j3 + ROOT * 3 + a] as f64;
        for (a, v) in d.iter_mut().enumerate() {
            *v += (at(t_in - 1, a) - at(from, a)) / persons as f64;
        }
    }
    d
}

/// The yaw of [`InputFrame::Travel`]: the direction of the group's mean root displacement
/// over the last [`lookback`] frames when it is at least [`TRAVEL_MIN_M`], else 0 (not
/// turned).
pub fn travel_yaw(poses: &[f32], persons: usize, t_in: usize) -> f64 {
    let d = mean_root_travel(poses, persons, t_in);
    if d[0].hypot(d[1]) >= TRAVEL_MIN_M {
        d[1].atan2(d[0])
    } else {
        0.0
    }
}

/// The yaw of [`InputFrame::FacingMoving`]: the body's [`facing_yaw`] when the group's mean
/// root moves at least [`TRAVEL_MIN_M`] over the last [`lookback`] frames, else 0.
pub fn moving_facing_yaw(poses: &[f32], persons: usize, t_in: usize, skeleton: Skeleton) -> f64 {
    let d = mean_root_travel(poses, persons, t_in);
    if d[0].hypot(d[1]) >= TRAVEL_MIN_M {
        facing_yaw(poses, persons, t_in, skeleton)
    } else {
        0.0
    }
}

/// Pedestrian `p`'s root velocity (m per frame) for the velocity prior: its mean
/// horizontal displacement per frame over the last [`lookback`] frames (z 0, so the
/// pelvis's bob is not carried on), from `[T_in, 15, 3]` poses.
pub fn root_velocity(poses: &[f32], t_in: usize) -> [f64; 3] {
    let d = mean_root_travel(poses, 1, t_in);
    let n = lookback(t_in) as f64;
    [d[0] / n, d[1] / n, 0.0]
}

/// Rotates every `[x, y, z]` of `values` about z by `angle` (radians), in place.
pub fn rotate_z(values: &mut [f64], angle: f64) {
    let (s, c) = angle.sin_cos();
    for xyz in values.chunks_exact_mut(3) {
        let (x, y) = (xyz[0], xyz[1]);
        xyz[0] = c * x - s * y;
        xyz[1] = s * x + c * y;
    }
}

/// Root trajectory `[T_in][3]` of pedestrian `p` of a `[P, T_in, 15, 3]` sample.
pub fn root_track(poses: &[f64], t_in: usize) -> Vec<[f64; 3]> {
    let j3 = NUM_JOINTS * 3;
    (0..t_in)
        .map(|t| {
            let o = t * j3 + ROOT * 3;
            [poses[o], poses[o + 1], poses[o + 2]]
        })
        .collect()
}

/// Features per (pedestrian, vehicle) pair of the vehicle context ([`vehicle_context`]).
pub const VEHICLE_CONTEXT_FEATURES: usize = 15;

/// Distances in the vehicle context are divided by this (m), so that a vehicle within the
/// 18 m group radius gives values of order 1.
const CONTEXT_METRES: f64 = 10.0;

/// The vehicle context of one pedestrian and one vehicle at the last observed frame, in
/// the network's frame (`model.vehicle_context`): the summary a driver would read off the
/// scene, where the paper's encoder has to discover it from a corner sequence through two
/// attention layers.
///
/// `root` is the pedestrian's root trajectory and `corners` the vehicle's `[T_in][8]`
/// corners (Waymo order, front = local `+l/2`, corners 0, 3, 4, 7). With `h` = `t_out`
/// frames (the forecast horizon) as the unit of time, the features are: the vehicle's
/// center relative to the root (x, y) and its distance; the vehicle's velocity (x, y) and
/// speed, and the speed's change over the last `h` frames (metres per horizon); its heading
/// (unit x, y); the root's position along and across the vehicle's heading; at constant
/// velocities the time of closest approach (in horizons, clamped to 0–3) and the distance
/// then; the distance from the root to the box's footprint; the closing speed (metres per
/// horizon). Lengths are divided by 10 m. Measured why (bench/vehicles): gradient-boosted
/// trees on these features cut the pelvis error of the speed-change samples by 12 %.
pub fn vehicle_context(root: &[[f64; 3]], corners: &[[[f64; 3]; 8]], t_out: usize) -> [f64; 15] {
    let t = root.len() - 1;
    let h = t_out.clamp(1, t.max(1));
    let center = |c: &[[f64; 3]; 8]| -> [f64; 2] {
        let mut m = [0.0; 2];
        for p in c {
            m[0] += p[0] / 8.0;
            m[1] += p[1] / 8.0;
        }
        m
    };
    let per_horizon = t_out as f64;
    // Velocity per frame between frames `a` and `a + 1` (the first pair when `a` is 0).
    let velocity = |a: usize| -> [f64; 2] {
        let (a, b) = if a == 0 { (0, 1.min(t)) } else { (a - 1, a) };
        let (ca, cb) = (center(&corners[a]), center(&corners[b]));
        [cb[0] - ca[0], cb[1] - ca[1]]
    };
    let c = center(&corners[t]);
    let v = velocity(t);
    let v_then = velocity(t - h.min(t));
    let speed = v[0].hypot(v[1]);
    let front = {
        let f = &corners[t];
        let fx = (f[0][0] + f[3][0] + f[4][0] + f[7][0]) / 4.0 - c[0];
        let fy = (f[0][1] + f[3][1] + f[4][1] + f[7][1]) / 4.0 - c[1];
        let n = fx.hypot(fy);
        if n > 1e-9 {
            [fx / n, fy / n]
        } else {
            [1.0, 0.0]
        }
    };
    let r = root[t];
    let pv = if t > 0 {
        [r[0] - root[t - 1][0], r[1] - root[t - 1][1]]
    } else {
        [0.0, 0.0]
    };
    let dp = [c[0] - r[0], c[1] - r[1]];
    let dv = [v[0] - pv[0], v[1] - pv[1]];
    let dist = dp[0].hypot(dp[1]);
    let vv = dv[0] * dv[0] + dv[1] * dv[1];
    let dpv = dp[0] * dv[0] + dp[1] * dv[1];
    let tca = if vv > 1e-12 {
        (-dpv / vv).clamp(0.0, 3.0 * per_horizon)
    } else {
        0.0
    };
    let dca = (dp[0] + dv[0] * tca).hypot(dp[1] + dv[1] * tca);
    let closing = if dist > 1e-9 { -dpv / dist } else { 0.0 };
    let along = -(dp[0] * front[0] + dp[1] * front[1]);
    let across = -(-dp[0] * front[1] + dp[1] * front[0]);
    let bottom: Vec<[f64; 3]> = corners[t][..4].to_vec();
    let gap = vehpose_data::geometry::footprint_distance(&bottom, r[0], r[1]);
    let m = CONTEXT_METRES;
    [
        dp[0] / m,
        dp[1] / m,
        dist / m,
        v[0] * per_horizon / m,
        v[1] * per_horizon / m,
        speed * per_horizon / m,
        (speed - v_then[0].hypot(v_then[1])) * per_horizon / m,
        front[0],
        front[1],
        along / m,
        across / m,
        tca / per_horizon,
        dca / m,
        gap / m,
        closing * per_horizon / m,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One frame of a body facing `yaw` in `skeleton`'s joint order: hips and shoulders
    /// 0.3 m apart across it.
    fn body_in(yaw: f64, skeleton: Skeleton) -> Vec<f32> {
        let mut p = vec![0f32; NUM_JOINTS * 3];
        let left = [-(yaw.sin()), yaw.cos()]; // +90° from the facing
        let [lh, rh, ls, rs] = skeleton.hips_and_shoulders();
        for (j, side) in [(lh, 1.0), (rh, -1.0), (ls, 1.0), (rs, -1.0)] {
            p[j * 3] = (0.15 * side * left[0]) as f32;
            p[j * 3 + 1] = (0.15 * side * left[1]) as f32;
            p[j * 3 + 2] = 1.0;
        }
        p
    }

    fn body(yaw: f64) -> Vec<f32> {
        body_in(yaw, Skeleton::Mrt)
    }

    /// The facing joints follow the skeleton: a 3DSkelMo body read as an MRT one (left and
    /// right swapped) faces backwards.
    #[test]
    fn facing_reads_the_joints_of_the_skeleton() {
        let sk = body_in(0.4, Skeleton::Skelmo);
        assert!((facing_yaw(&sk, 1, 1, Skeleton::Skelmo) - 0.4).abs() < 1e-5);
        let wrong = facing_yaw(&sk, 1, 1, Skeleton::Mrt);
        assert!(
            (wrong - (0.4 - std::f64::consts::PI)).abs() < 1e-5,
            "{wrong}"
        );
    }

    #[test]
    fn facing_follows_the_hips_and_shoulders() {
        for yaw in [0.0, 0.7, 2.5, -1.9] {
            let got = facing_yaw(&body(yaw), 1, 1, Skeleton::Mrt);
            let d = (got - yaw).rem_euclid(std::f64::consts::TAU);
            assert!(d.min(std::f64::consts::TAU - d) < 1e-5, "{yaw} → {got}");
        }
        // Two people facing opposite ways cancel out: the first one's facing wins.
        let mut two = body(0.3);
        two.extend(body(0.3 + std::f64::consts::PI));
        assert!((facing_yaw(&two, 2, 1, Skeleton::Mrt) - 0.3).abs() < 1e-5);
        // No skeleton: 0.
        assert_eq!(facing_yaw(&[0.0; 45], 1, 1, Skeleton::Mrt), 0.0);
    }

    /// `frames` of `body(facing)` whose root moves `step` per frame along `travel`.
    fn walking(facing: f64, travel: f64, step: f64, frames: usize) -> Vec<f32> {
        let one = body(facing);
        (0..frames)
            .flat_map(|t| {
                let (dx, dy) = (
                    (step * t as f64 * travel.cos()) as f32,
                    (step * t as f64 * travel.sin()) as f32,
                );
                one.chunks_exact(3)
                    .flat_map(move |j| [j[0] + dx, j[1] + dy, j[2]])
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    #[test]
    fn travel_takes_the_way_walked_and_no_turn_when_standing() {
        // Walking backwards-sideways: facing 0.3 rad, travelling 2.0 rad at 0.1 m/frame.
        let moving = walking(0.3, 2.0, 0.1, 20);
        assert!((travel_yaw(&moving, 1, 20) - 2.0).abs() < 1e-5);
        assert!((facing_yaw(&moving, 1, 20, Skeleton::Mrt) - 0.3).abs() < 1e-5);
        // 0.02 m/frame over the last 5 frames is 0.1 m < TRAVEL_MIN_M: not turned.
        let standing = walking(0.3, 2.0, 0.02, 20);
        assert_eq!(travel_yaw(&standing, 1, 20), 0.0);
        // The facing of a mover, none of a stander.
        assert!((moving_facing_yaw(&moving, 1, 20, Skeleton::Mrt) - 0.3).abs() < 1e-5);
        assert_eq!(moving_facing_yaw(&standing, 1, 20, Skeleton::Mrt), 0.0);
        // Only the last quarter counts: standing still there after walking off.
        let mut stopped = walking(0.3, 2.0, 0.1, 20);
        let last = stopped[14 * 45..15 * 45].to_vec();
        for t in 15..20 {
            stopped[t * 45..(t + 1) * 45].copy_from_slice(&last);
        }
        assert_eq!(travel_yaw(&stopped, 1, 20), 0.0);
    }

    #[test]
    fn root_velocity_is_the_mean_horizontal_step_over_the_lookback() {
        assert_eq!(lookback(20), 5);
        assert_eq!(lookback(50), 12);
        assert_eq!(lookback(2), 1);
        let mut p = walking(0.0, 0.5, 0.08, 20);
        // A vertical bob at the end is not carried on.
        for t in 15..20 {
            p[t * 45 + ROOT * 3 + 2] += 0.01 * t as f32;
        }
        let v = root_velocity(&p, 20);
        assert!((v[0] - 0.08 * 0.5f64.cos()).abs() < 1e-6, "{v:?}");
        assert!((v[1] - 0.08 * 0.5f64.sin()).abs() < 1e-6, "{v:?}");
        assert_eq!(v[2], 0.0);
    }

    #[test]
    fn rotating_by_minus_the_facing_makes_it_face_x() {
        let mut p: Vec<f64> = body(1.2).into_iter().map(f64::from).collect();
        rotate_z(&mut p, -1.2);
        let p: Vec<f32> = p.into_iter().map(|v| v as f32).collect();
        assert!(facing_yaw(&p, 1, 1, Skeleton::Mrt).abs() < 1e-5);
    }

    #[test]
    fn fit_gives_rms_per_channel_and_shapes_are_checked() {
        let mut fit = InputScaleFit::new(2, VehicleInput::Relative);
        let mut coef = vec![0.0; 2 * 45];
        for j in 0..15 {
            coef[j * 3] = 2.0; // coefficient 0, x
            coef[45 + j * 3 + 2] = -1.0; // coefficient 1, z
        }
        fit.add_pedestrian(&coef);
        fit.add_query(&[3.0, 0.0, 0.0, -3.0, 4.0, 0.0]);
        fit.add_vehicle(&[1.0, 2.0, 0.0, 1.0, -2.0, 0.0]);
        let s = fit.finish();
        assert_eq!(s.pedestrian, vec![[2.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(s.query, [3.0, 8f64.sqrt(), 0.0]);
        assert_eq!(s.vehicle, vec![[1.0, 2.0, 0.0]]);
        assert_eq!(s.pedestrian_factor(0, 0), 0.5);
        assert_eq!(
            s.pedestrian_factor(0, 1),
            1.0,
            "a zero channel stays unscaled"
        );
        assert!(s.validate(2, VehicleInput::Relative).is_ok());
        assert!(s.validate(2, VehicleInput::Paper).is_err());
        assert!(s.validate(3, VehicleInput::Relative).is_err());
    }

    /// A box 2 m wide and 4 m long, heading +x, its center at `(x, y)`.
    fn box_at(x: f64, y: f64) -> [[f64; 3]; 8] {
        let local = [(2.0, 1.0), (-2.0, 1.0), (-2.0, -1.0), (2.0, -1.0)];
        std::array::from_fn(|c| {
            let (lx, ly) = local[c % 4];
            [x + lx, y + ly, if c < 4 { 0.0 } else { 1.5 }]
        })
    }

    /// A vehicle 20 m behind a standing pedestrian's crossing point, driving at 1 m per
    /// frame along +x with 5 m lateral offset: every feature by hand.
    #[test]
    fn vehicle_context_by_hand() {
        let t_in = 5;
        let t_out = 4;
        let root = vec![[0.0, 0.0, 0.9]; t_in];
        // Center x at frame t: −24 + t (so −20 at the last frame), y = −5; constant speed.
        let corners: Vec<_> = (0..t_in).map(|t| box_at(-24.0 + t as f64, -5.0)).collect();
        let f = vehicle_context(&root, &corners, t_out);
        let want = [
            -2.0,                                  // x −20 m / 10
            -0.5,                                  // y −5 m / 10
            (425.0f64).sqrt() / 10.0,              // distance
            0.4,                                   // vx 1 m/frame × 4 frames / 10
            0.0,                                   // vy
            0.4,                                   // speed
            0.0,                                   // no speed change
            1.0,                                   // heading x
            0.0,                                   // heading y
            2.0,                                   // the pedestrian is 20 m ahead of the vehicle …
            0.5,                                   // … and 5 m to its left
            3.0,                         // closest approach in 20 frames: clamped to 3 horizons
            (5.0f64).hypot(8.0) / 10.0,  // distance then: x −20 + 12, y −5
            (18.0f64).hypot(4.0) / 10.0, // to the footprint's corner (−18, −4)
            20.0 / (425.0f64).sqrt() * 4.0 / 10.0, // closing speed per horizon
        ];
        for (i, (a, b)) in f.iter().zip(want).enumerate() {
            assert!((a - b).abs() < 1e-9, "feature {i}: {a} vs {b}");
        }
        // Moving the vehicle changes where it is, not how it moves.
        let moved: Vec<_> = (0..t_in).map(|t| box_at(-14.0 + t as f64, -5.0)).collect();
        let g = vehicle_context(&root, &moved, t_out);
        assert!((g[0] + 1.0).abs() < 1e-9 && (g[3] - f[3]).abs() < 1e-12);
        assert!(
            (g[11] - 2.5).abs() < 1e-9,
            "closest approach in 10 frames: {}",
            g[11]
        );
    }
}
