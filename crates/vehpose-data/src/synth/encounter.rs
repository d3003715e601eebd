//! A hand-built encounter for tests and demonstrations: one pedestrian waiting at the curb
//! of a crosswalk and (optionally) one car approaching in the near lane, courteous or
//! assertive. Everything else — the pedestrian's body, critical gap, reaction delay, the
//! look time at the curb — is identical between the variants, so any difference in the
//! pedestrian's future is caused by the vehicle alone.

use super::body::BodyParams;
use super::pedestrians::{Ped, PedKind, ROLLING_PROB, Spot, Task};
use super::sim::{DT, World};
use super::street::{Crosswalk, HIGH, LOW, Street};
use super::vehicles::{Vehicle, VehicleKind, VehicleSpec};
use super::{InteractionStats, SynthConfig, rng_for, scene_seed};
use crate::scene::Scene;
use std::f64::consts::FRAC_PI_2;

/// One pedestrian at the curb, one approaching car.
#[derive(Clone, Debug)]
pub struct Encounter {
    /// Whether there is a car at all (the empty-road baseline when false).
    pub with_vehicle: bool,
    /// Whether its driver yields to pedestrians waiting at the curb.
    pub courteous: bool,
    /// Distance from the car's front bumper to the crosswalk at t = 0 (m).
    pub vehicle_distance_m: f64,
    /// The car's initial and desired speed (m/s).
    pub vehicle_speed: f64,
    /// Length of the scene (s).
    pub duration_s: f64,
    /// Output frame rate (Hz).
    pub fps: f64,
    /// Seed of the pedestrian's body and of the in-simulation random decisions.
    pub seed: u64,
}

impl Default for Encounter {
    fn default() -> Self {
        Encounter {
            with_vehicle: true,
            courteous: true,
            vehicle_distance_m: 40.0,
            vehicle_speed: 11.0,
            duration_s: 8.0,
            fps: 25.0,
            seed: 1,
        }
    }
}

/// What happened in an [`Encounter`].
#[derive(Clone, Debug)]
pub struct EncounterOutcome {
    /// The scene (noise-free, no dropouts): the pedestrian is `ped-000`, the car `veh-000`.
    pub scene: Scene,
    pub stats: InteractionStats,
    /// When the pedestrian started to cross (s), if they did.
    pub crossing_start_s: Option<f64>,
    /// When the car's rear passed the far edge of the crosswalk (s), if it did.
    pub vehicle_passed_s: Option<f64>,
    /// The car's lowest speed (m/s).
    pub vehicle_min_speed: f64,
}

/// Simulates the encounter: a street with one lane per direction (3.5 m) and one crosswalk
/// (3.5 m wide) at x = 0; the pedestrian stands at its low-side curb facing the road at
/// t = 0 with a 4.5 s critical gap and a 0.5 s reaction delay; the car drives towards +x in
/// the near lane.
pub fn simulate_encounter(e: &Encounter) -> EncounterOutcome {
    let seed = scene_seed(e.seed, 0);
    let cw = Crosswalk { x: 0.0, width: 3.5 };
    let street = Street::build(1, 1, 3.5, [3.0, 3.0], 30.0, vec![cw], 0.0, [0.0; 3]);
    let mut rng = rng_for(seed, 2);
    let body = BodyParams::random(&mut rng);
    let spot = Spot {
        x: 0.0,
        side: LOW,
        cw: Some(0),
    };
    let far_y = street.walk_y(HIGH, 0.5);
    let tasks = vec![
        Task::curb(spot),
        Task::Walk {
            to: [0.8, far_y],
            speed: 1.3,
            arrive: false,
            exit: false,
        },
        Task::Walk {
            to: [31.0, far_y],
            speed: 1.3,
            arrive: false,
            exit: true,
        },
    ];
    let pos = [0.0, street.curb_offset(LOW, 0.5)];
    let mut ped = Ped::new(
        &mut rng,
        ROLLING_PROB,
        PedKind::Crosser,
        body,
        1.3,
        pos,
        FRAC_PI_2,
        0.0,
        tasks,
        0.0,
    );
    ped.crit_gap = 4.5;
    ped.reaction = 0.5;
    ped.distracted = false;
    let mut vehicles = Vec::new();
    if e.with_vehicle {
        let spec = VehicleSpec {
            kind: VehicleKind::Car,
            length: 4.6,
            width: 1.85,
            height: 1.5,
            v0: e.vehicle_speed,
            a_max: 1.5,
            b_comf: 2.5,
            headway: 1.4,
            courteous: e.courteous,
            lat_frac: 0.0,
        };
        let front = -street.crosswalks[0].width / 2.0 - e.vehicle_distance_m;
        let s = front - spec.length / 2.0;
        vehicles.push(Vehicle::new(0, spec, &street, 0, s, e.vehicle_speed));
    }
    let cw_far = street.crosswalks[0].width / 2.0;
    let mut world = World::new(street, e.duration_s, vehicles, Vec::new(), vec![ped], 0.0);
    let initial = world.clone();
    world.run();
    let crossing_start_s = world.peds[0].cross_start;
    let (mut vehicle_passed_s, mut vehicle_min_speed) = (None, f64::INFINITY);
    if let Some(v) = world.finished.first().or(world.vehicles.first()) {
        let half = v.spec.length / 2.0;
        vehicle_passed_s = v
            .rec
            .iter()
            .position(|&s| s - half > cw_far)
            .map(|i| (i + v.rec_first) as f64 * DT);
        // Speed from the recorded positions.
        for w in v.rec.windows(2) {
            vehicle_min_speed = vehicle_min_speed.min((w[1] - w[0]) / DT);
        }
    }
    let cfg = SynthConfig {
        fps: e.fps,
        duration_s: e.duration_s,
        noise_m: 0.0,
        dropout_prob: 0.0,
        ..SynthConfig::default()
    };
    let horizon = super::effect_horizon_frames(&cfg);
    let effects = initial.vehicle_effects(&world, &cfg, horizon);
    let (scene, stats) = world.into_scene(
        &cfg,
        "encounter".into(),
        &mut super::sim::Xoshiro::new(seed, 4),
        &mut super::sim::Xoshiro::new(seed, 5),
        Some((horizon, effects)),
    );
    EncounterOutcome {
        scene,
        stats,
        crossing_start_s,
        vehicle_passed_s,
        vehicle_min_speed,
    }
}
