//! Subsets of samples where vehicles should matter, for evaluation (issue 13): metrics over
//! all samples hide what happens in the 10–20 % of windows where a pedestrian reacts to a
//! vehicle, so reports give them beside the overall numbers.
//!
//! Definitions (on one sample's observed and true future poses and its vehicles' observed
//! corners, in the normalised sample frame):
//! - **near-vehicle**: some vehicle's footprint (the bottom face of its box) is within
//!   [`NEAR_VEHICLE_M`] (horizontally) of some pedestrian's root at the last observed frame;
//! - **speed-change**: for some pedestrian, the mean horizontal root speed over the last
//!   0.5 s of the forecast differs from that over the last 0.5 s observed by at least
//!   [`SPEED_CHANGE_MPS`] — starting, stopping, hurrying, stepping back;
//! - **vehicle-caused** (issue 30): for some pedestrian, the vehicle effect at the last
//!   forecast frame — how far the pelvis is from where it would have been had the vehicles
//!   vanished at the last observed frame, by the generator's counterfactual replay
//!   ([`crate::interactions`]) — is at least [`VEHICLE_CAUSED_M`];
//! - **vehicle-free**: for every pedestrian it is below [`VEHICLE_FREE_M`].
//!
//! The last two exist only for samples whose set knows the effects (synthetic sets); a real
//! set's samples are in neither, so its reports do not show them.
//!
//! The Python peer in `bench/vehicles/peer.py` uses the same definitions.

use serde::{Deserialize, Serialize};

use crate::geometry::{NUM_CORNERS, footprint_distance};
use crate::skeleton::{NUM_JOINTS, ROOT};

/// Radius of the near-vehicle subset (m).
pub const NEAR_VEHICLE_M: f64 = 5.0;
/// Threshold of the speed-change subset (m/s).
pub const SPEED_CHANGE_MPS: f64 = 0.5;
/// Vehicle effect at the last horizon (m) from which a sample is vehicle-caused.
pub const VEHICLE_CAUSED_M: f64 = 0.25;
/// Vehicle effect at the last horizon (m) below which a sample is vehicle-free.
pub const VEHICLE_FREE_M: f64 = 0.05;
/// Length of the two speed windows of the speed-change subset (s).
const SPEED_WINDOW_S: f64 = 0.5;

const POSE: usize = NUM_JOINTS * 3;
const CORNERS: usize = NUM_CORNERS * 3;

/// A named subset of the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Subset {
    /// Every sample.
    All,
    /// A vehicle within 5 m of a pedestrian at the last observed frame.
    NearVehicle,
    /// A pedestrian whose speed changes by ≥ 0.5 m/s within the forecast second.
    SpeedChange,
    /// A pedestrian whose pelvis at the last horizon is ≥ 0.25 m from where it would have
    /// been without the vehicles (synthetic samples).
    VehicleCaused,
    /// Every pedestrian's vehicle effect below 0.05 m (synthetic samples).
    VehicleFree,
}

impl Subset {
    /// Every subset, in report order.
    pub const ALL: [Subset; 5] = [
        Subset::All,
        Subset::NearVehicle,
        Subset::SpeedChange,
        Subset::VehicleCaused,
        Subset::VehicleFree,
    ];

    /// Kebab-case name.
    pub fn name(self) -> &'static str {
        match self {
            Subset::All => "all",
            Subset::NearVehicle => "near-vehicle",
            Subset::SpeedChange => "speed-change",
            Subset::VehicleCaused => "vehicle-caused",
            Subset::VehicleFree => "vehicle-free",
        }
    }

    /// One line saying what is in it.
    pub fn description(self) -> &'static str {
        match self {
            Subset::All => "every test sample",
            Subset::NearVehicle => {
                "a vehicle within 5 m of a pedestrian at the last observed frame"
            }
            Subset::SpeedChange => "a pedestrian's speed changes by ≥ 0.5 m/s within the forecast",
            Subset::VehicleCaused => {
                "without the vehicles, a pedestrian's pelvis would be ≥ 0.25 m elsewhere at the \
                 last horizon (the generator's counterfactual replay)"
            }
            Subset::VehicleFree => {
                "without the vehicles, every pelvis would be within 0.05 m at the last horizon"
            }
        }
    }

    /// Whether a sample with these flags is in the subset.
    pub fn contains(self, f: &SampleFlags) -> bool {
        match self {
            Subset::All => true,
            Subset::NearVehicle => f.near_vehicle,
            Subset::SpeedChange => f.speed_change,
            Subset::VehicleCaused => f.vehicle_caused,
            Subset::VehicleFree => f.vehicle_free,
        }
    }
}

/// What one sample is, for the subsets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleFlags {
    /// Horizontal distance (m) from the nearest pedestrian root to the nearest vehicle
    /// footprint at the last observed frame (infinite without vehicles).
    pub nearest_vehicle_m: f64,
    /// The largest change of horizontal root speed (m/s) over the pedestrians.
    pub speed_change_mps: f64,
    pub near_vehicle: bool,
    pub speed_change: bool,
    /// The largest vehicle effect at the last horizon over the pedestrians (m), where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle_effect_m: Option<f64>,
    #[serde(default)]
    pub vehicle_caused: bool,
    #[serde(default)]
    pub vehicle_free: bool,
}

/// Mean horizontal root speed (m/s) over the last `n` frames of a `[frames][15][3]` track.
fn end_speed(track: &[f32], frames: usize, n: usize, fps: f64) -> f64 {
    let (a, b) = (
        &track[(frames - n) * POSE + ROOT * 3..],
        &track[(frames - 1) * POSE + ROOT * 3..],
    );
    ((b[0] - a[0]) as f64).hypot((b[1] - a[1]) as f64) * fps / (n - 1) as f64
}

/// The flags of one sample: `observed` `[P][t_in][15][3]`, `future` `[P][t_out][15][3]`,
/// `corners` `[K][t_in][8][3]` (observed frames only), `effect` `[P][t_out][3]` (the vehicle
/// effect, where known).
#[allow(clippy::too_many_arguments)]
pub fn sample_flags(
    observed: &[f32],
    future: &[f32],
    corners: &[f32],
    effect: Option<&[f32]>,
    persons: usize,
    t_in: usize,
    t_out: usize,
    fps: f64,
) -> SampleFlags {
    let vehicle_effect_m = effect.map(|e| {
        (0..persons)
            .map(|p| {
                let d = &e[(p * t_out + t_out - 1) * 3..(p * t_out + t_out) * 3];
                (d.iter().map(|&v| (v as f64).powi(2)).sum::<f64>()).sqrt()
            })
            .fold(0.0, f64::max)
    });
    let n = ((SPEED_WINDOW_S * fps).round() as usize).clamp(2, t_in.min(t_out).max(2));
    let mut change = 0.0f64;
    let mut nearest = f64::INFINITY;
    let vehicles = corners.len() / (t_in * CORNERS).max(1);
    for p in 0..persons {
        let obs = &observed[p * t_in * POSE..(p + 1) * t_in * POSE];
        if t_out >= 2 {
            let fut = &future[p * t_out * POSE..(p + 1) * t_out * POSE];
            let n_obs = n.min(t_in);
            let n_fut = n.min(t_out);
            change = change
                .max((end_speed(fut, t_out, n_fut, fps) - end_speed(obs, t_in, n_obs, fps)).abs());
        }
        let root = &obs[(t_in - 1) * POSE + ROOT * 3..];
        for k in 0..vehicles {
            let at = (k * t_in + t_in - 1) * CORNERS;
            let c: Vec<[f64; 3]> = corners[at..at + CORNERS]
                .chunks_exact(3)
                .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
                .collect();
            nearest = nearest.min(footprint_distance(&c, root[0] as f64, root[1] as f64));
        }
    }
    SampleFlags {
        nearest_vehicle_m: nearest,
        speed_change_mps: change,
        near_vehicle: nearest <= NEAR_VEHICLE_M,
        speed_change: change >= SPEED_CHANGE_MPS,
        vehicle_effect_m,
        vehicle_caused: vehicle_effect_m.is_some_and(|m| m >= VEHICLE_CAUSED_M),
        vehicle_free: vehicle_effect_m.is_some_and(|m| m < VEHICLE_FREE_M),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::VehicleBox;

    /// A `[frames][15][3]` track whose every joint moves along x at `speed(t)` m/s.
    fn track(frames: usize, fps: f64, x0: f64, speed: impl Fn(usize) -> f64) -> Vec<f32> {
        let mut x = x0;
        let mut out = Vec::new();
        for t in 0..frames {
            if t > 0 {
                x += speed(t) / fps;
            }
            for _ in 0..NUM_JOINTS {
                out.extend([x as f32, 0.0, 1.0]);
            }
        }
        out
    }

    #[test]
    fn a_pedestrian_who_starts_walking_changes_speed_and_a_close_car_is_near() {
        let (t_in, t_out, fps) = (20, 10, 10.0);
        let obs = track(t_in, fps, -1.9, |_| 0.0);
        let walk = track(t_out, fps, 0.0, |_| 1.4);
        let stand = track(t_out, fps, 0.0, |_| 0.0);
        let car = VehicleBox {
            center: [0.0, 4.0, 0.75],
            length: 4.5,
            width: 1.8,
            height: 1.5,
            heading: 0.0,
        };
        let corners: Vec<f32> = (0..t_in)
            .flat_map(|_| car.corners().into_iter().flatten().map(|v| v as f32))
            .collect();
        let f = sample_flags(&obs, &walk, &corners, None, 1, t_in, t_out, fps);
        assert!((f.speed_change_mps - 1.4).abs() < 1e-4, "{f:?}");
        assert!(f.speed_change && f.near_vehicle);
        assert!(
            (f.nearest_vehicle_m - 3.1).abs() < 1e-4,
            "4 m − half the width"
        );
        let f = sample_flags(&obs, &stand, &[], None, 1, t_in, t_out, fps);
        assert!(!f.speed_change && !f.near_vehicle && f.nearest_vehicle_m.is_infinite());
        assert!(Subset::All.contains(&f) && !Subset::SpeedChange.contains(&f));
        // Without known effects a sample is in neither cause subset; with them, the
        // largest effect at the last horizon decides.
        assert!(!Subset::VehicleCaused.contains(&f) && !Subset::VehicleFree.contains(&f));
        let mut effect = vec![0.0f32; 2 * t_out * 3];
        effect[(t_out - 1) * 3] = 0.3; // person 0, last horizon, x
        let e = sample_flags(
            &obs,
            &stand,
            &[],
            Some(&effect[..t_out * 3]),
            1,
            t_in,
            t_out,
            fps,
        );
        assert!(e.vehicle_caused && !e.vehicle_free && e.vehicle_effect_m == Some(0.3f32 as f64));
        effect[(t_out - 1) * 3] = 0.01;
        let e = sample_flags(
            &obs,
            &stand,
            &[],
            Some(&effect[..t_out * 3]),
            1,
            t_in,
            t_out,
            fps,
        );
        assert!(!e.vehicle_caused && e.vehicle_free);
    }
}
