//! Synthetic pedestrian–vehicle interaction scenes, deterministic by seed.
//!
//! The point of these scenes: **the vehicles carry information about each pedestrian's next
//! second that the pedestrian's own past does not.** Whether a pedestrian waiting at the curb
//! starts to cross depends on the approaching car — a courteous driver slows down and the
//! pedestrian goes; an assertive one keeps going and the pedestrian waits until it has
//! passed, then goes. A forecasting model trained on them can beat a pedestrian-only model
//! only by looking at the vehicles.
//!
//! # Behaviour model
//!
//! *Street* (`synth/street.rs`). A straight road with 1–2 lanes per direction (3.2–3.7 m,
//! right-hand traffic), a 2.5–4 m sidewalk on each side with building doors along its outer
//! edge, and 1–3 crosswalks (3–4 m wide, ≥ 14 m apart) in a 30–56 m long pedestrian area.
//! The street is placed in the world by a random yaw and offset (±300 m, ground height
//! ±0.3 m); world frame z up, metres.
//!
//! *Vehicles* (`synth/vehicles.rs`). Cars (50 %), SUVs, vans, trucks and buses of realistic
//! sizes enter each lane 40 m before the observed stretch (the pedestrian area plus 45 m at
//! each end) as a Poisson process (a per-scene traffic level around
//! [`SynthConfig::vehicles_per_lane_per_s`]), and follow the lane at a desired speed of
//! 7–14 m/s with the Intelligent Driver Model: car following, and braking for pedestrians on
//! the road in, or about to enter, the lane corridor ahead. Every driver yields to a
//! pedestrian crossing on a crosswalk who still has to pass its lane, if it can stop with
//! ≤ 4 m/s²; *courteous* drivers (probability [`SynthConfig::courteous_prob`], 0.5) also slow
//! down and stop before a crosswalk where someone waits at the curb (if they can stop with
//! ≤ 3 m/s²), and wait there until nobody waits or crosses; *assertive* drivers keep going.
//! Hard guarantee: a vehicle never advances into a pedestrian (its box grown by the
//! pedestrian's body extent and a 0.1 m margin never reaches anyone in its corridor ahead),
//! and pedestrians never step into a grown box, so no joint is ever inside a box. Boxes
//! stand on the ground (centre at half the height), heading along the lane, and are written
//! while their centre is in the observed stretch, so tracks start and end mid-scene.
//!
//! *Pedestrians* (`synth/pedestrians.rs`). About [`SynthConfig::pedestrians_per_scene`] per
//! scene (Poisson), preferred speed 1.0–1.6 m/s, entering and leaving at the ends of the area
//! or through doors (35 %): sidewalk walkers (some pause at a shop window or look at the
//! street, some turn around), idle groups of 2–4 (12 %) standing in a circle for 5–40 s
//! before leaving together, and crossers ([`SynthConfig::crosser_fraction`]), who walk to a
//! crosswalk (or, [`SynthConfig::jaywalk_prob`], to a mid-block point). Most of them (60 %)
//! look 2.5 m before the curb: if no vehicle blocks the crossing then, they walk straight
//! onto the road without stopping, as people do at a clear crossing; the others, and every
//! crosser who finds the road blocked, stop at the curb facing the road, look for 0.4–1.5 s
//! (the trunk turns towards the most urgent vehicle) and wait for a gap. *Gap acceptance:* of the nearest vehicle of each lane (those behind it are
//! held up by it), one blocks if it would meet the pedestrian anywhere on the planned crossing
//! or — in the lanes of the near half of the road — reach the crossing line within the
//! pedestrian's critical gap (3–6 s); unless it is visibly stopping for them (yielding at
//! this crosswalk and slow or braking). The pedestrian starts a reaction delay (0.3–0.8 s)
//! after the gap opens, crosses at 1.1–1.25× the preferred speed and walks on along the far
//! sidewalk. One crosser in five is inattentive at the first decision (accepts gaps of less
//! than half the critical gap, does not check the whole crossing). On the road, once a
//! reaction delay has passed, a pedestrian who finds a vehicle on a collision course that is
//! not stopping reacts: if hurrying (2–2.5 m/s) gets them through first, they speed up;
//! otherwise within 1.2 m of the curb they step back to it (walking backwards, still facing
//! the road) and wait again, and farther out they stop before the threatened lane until it has
//! passed. Crossers reach the curb at a uniform time from 3 s before the window to 1 s before
//! its end (half of them come out of a door 3–15 m away, half go into one after crossing);
//! walkers' spawn times are spread over every time that lets them appear in the window.
//! Optional short detection gaps ([`SynthConfig::dropout_prob`]) mimic real data.
//!
//! *Body* (`synth/body.rs`). A kinematic 15-joint skeleton per person (height 1.5–1.95 m,
//! jittered limb proportions, stride, arm swing, elbow bend, lean): gait phase advancing with
//! speed over a step length growing with √speed, planted stance feet, knee and hip flexion in
//! swing, opposite arm swing, vertical pelvis bob from the leg geometry, lateral weight shift,
//! idle sway when standing, heading following the walking direction smoothly, the gait run
//! backwards when stepping back. Every joint is its parent plus a rotated fixed-length
//! segment, so bone lengths are exactly constant; then Gaussian noise
//! ([`SynthConfig::noise_m`]) per coordinate. Ankles are 0.065–0.09 m above the ground.
//!
//! *Time.* The simulation runs on a fixed 40 ms step from 8 s before the window (traffic is
//! placed along the lanes at that moment, spaced like the arrival process, and pedestrians
//! due earlier are moved along their plans to where they would be); output frames (at
//! [`SynthConfig::fps`]; frame f at round(f · 10⁶ / fps) µs) interpolate between steps, so a
//! seed gives the same motion at every frame rate. Scene `index` depends on `(seed, index)`
//! and the parameters alone (independent random streams for the layout, traffic,
//! pedestrians, in-simulation decisions, noise and dropouts), whatever the thread count.
//!
//! *Statistics* ([`InteractionStats`]) count, per scene and set, the pedestrians whose motion
//! changed because of a vehicle inside the window — waited at the curb for a vehicle, started
//! after waiting (and among those, because a vehicle stopped for them), sped up, stepped
//! back, hesitated on the road — and the crossings, vehicles and rows.

pub(crate) mod body;
mod encounter;
pub(crate) mod pedestrians;
pub(crate) mod sim;
pub(crate) mod street;
pub(crate) mod vehicles;

pub use encounter::{Encounter, EncounterOutcome, simulate_encounter};

use crate::error::{Error, Result};
use crate::format::{SceneSetWriter, WriteOptions};
use crate::scene::Scene;
use crate::skeleton::Skeleton;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Parameters of a synthetic scene set. The default is Waymo-3DSkelMo-like per scene (17 s,
/// ~27 pedestrians, 25 fps) but only 8 scenes; `scenes: 837` gives the dataset's scale.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct SynthConfig {
    /// Number of scenes of a set (indices 0..scenes).
    pub scenes: usize,
    /// Master seed: scene `i` depends on (`seed`, `i`) only.
    pub seed: u64,
    /// Output frame rate (Hz).
    pub fps: f64,
    /// Scene length (s); frames at 0, 1/fps, … up to `duration_s`.
    pub duration_s: f64,
    /// Mean number of pedestrians (tracks) per scene (Poisson).
    pub pedestrians_per_scene: f64,
    /// Standard deviation of the Gaussian joint noise per coordinate (m).
    pub noise_m: f64,
    /// Rate of short detection gaps (0.08–0.25 s) per pedestrian and second of track.
    pub dropout_prob: f64,
    /// Probability that a driver is courteous (yields to pedestrians waiting at the curb).
    pub courteous_prob: f64,
    /// Mean vehicle arrival rate per lane (vehicles/s); each scene scales it by 0.5–1.5.
    pub vehicles_per_lane_per_s: f64,
    /// Fraction of pedestrians that cross the road.
    pub crosser_fraction: f64,
    /// Fraction of crossers that jaywalk mid-block instead of using a crosswalk.
    pub jaywalk_prob: f64,
    /// Fraction of crossers who walk straight onto the road when it looks clear 2.5 m
    /// before the curb; the others always stop there to look first, whatever the traffic.
    pub rolling_prob: f64,
    /// Horizon (s) of the vehicle effects computed by counterfactual replay for every
    /// pedestrian and frame ([`crate::interactions`]); 0 computes none.
    pub effect_horizon_s: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            scenes: 8,
            seed: 0,
            fps: 25.0,
            duration_s: 17.0,
            pedestrians_per_scene: 27.0,
            noise_m: 0.005,
            dropout_prob: 0.02,
            courteous_prob: 0.5,
            vehicles_per_lane_per_s: 0.2,
            crosser_fraction: 0.45,
            jaywalk_prob: 0.2,
            rolling_prob: pedestrians::ROLLING_PROB,
            effect_horizon_s: 1.0,
        }
    }
}

/// The highest rate of detection gaps per pedestrian and second that [`SynthConfig`]
/// accepts.
pub const MAX_DROPOUT_PER_S: f64 = 1.0;

impl SynthConfig {
    /// Checks every parameter; `Error::Invalid` names the first bad one.
    pub fn validate(&self) -> Result<()> {
        fn bad(msg: String) -> Result<()> {
            Err(Error::Invalid(format!("synthetic scenes: {msg}")))
        }
        let finite = [
            ("fps", self.fps),
            ("duration_s", self.duration_s),
            ("pedestrians_per_scene", self.pedestrians_per_scene),
            ("noise_m", self.noise_m),
            ("dropout_prob", self.dropout_prob),
            ("courteous_prob", self.courteous_prob),
            ("vehicles_per_lane_per_s", self.vehicles_per_lane_per_s),
            ("crosser_fraction", self.crosser_fraction),
            ("jaywalk_prob", self.jaywalk_prob),
            ("rolling_prob", self.rolling_prob),
            ("effect_horizon_s", self.effect_horizon_s),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return bad(format!("{name} must be a finite number, got {v}"));
        }
        if self.scenes == 0 {
            return bad("scenes must be at least 1".into());
        }
        if self.fps <= 0.0 || self.fps > 1000.0 {
            return bad(format!("fps must be in (0, 1000], got {}", self.fps));
        }
        if self.duration_s <= 0.0 || self.duration_s > 3600.0 {
            return bad(format!(
                "duration_s must be in (0, 3600] seconds, got {}",
                self.duration_s
            ));
        }
        if self.duration_s * self.fps > 1e6 {
            return bad(format!(
                "{} s at {} fps is more than a million frames per scene",
                self.duration_s, self.fps
            ));
        }
        if !(0.0..=10.0).contains(&self.effect_horizon_s) {
            return bad(format!(
                "effect_horizon_s must be in [0, 10] seconds, got {}",
                self.effect_horizon_s
            ));
        }
        if self.pedestrians_per_scene < 0.0 || self.pedestrians_per_scene > 1000.0 {
            return bad(format!(
                "pedestrians_per_scene must be in [0, 1000], got {}",
                self.pedestrians_per_scene
            ));
        }
        if self.noise_m < 0.0 || self.noise_m > 0.5 {
            return bad(format!(
                "noise_m must be in [0, 0.5] m, got {}",
                self.noise_m
            ));
        }
        // Short detection gaps: a rate above one per second of track would leave no track
        // whole (`--dropout 2` was accepted, read as a probability).
        if !(0.0..=MAX_DROPOUT_PER_S).contains(&self.dropout_prob) {
            return bad(format!(
                "dropout_prob (short detection gaps per pedestrian and second of track) must \
                 be in [0, {MAX_DROPOUT_PER_S}], got {}",
                self.dropout_prob
            ));
        }
        if !(0.0..=2.0).contains(&self.vehicles_per_lane_per_s) {
            return bad(format!(
                "vehicles_per_lane_per_s must be in [0, 2], got {}",
                self.vehicles_per_lane_per_s
            ));
        }
        for (name, v) in [
            ("courteous_prob", self.courteous_prob),
            ("crosser_fraction", self.crosser_fraction),
            ("jaywalk_prob", self.jaywalk_prob),
            ("rolling_prob", self.rolling_prob),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} is a probability in [0, 1], got {v}"));
            }
        }
        if self.crosser_fraction > 0.88 {
            return bad(format!(
                "crosser_fraction must be at most 0.88 (12 % are idle groups), got {}",
                self.crosser_fraction
            ));
        }
        Ok(())
    }
}

/// Counts of a scene or a set: agents, rows, and the pedestrians whose motion changed because
/// of a vehicle inside the scene's time window (each pedestrian counted once per kind).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InteractionStats {
    pub scenes: usize,
    /// Frames over all scenes.
    pub frames: usize,
    /// Pedestrian tracks written.
    pub pedestrians: usize,
    /// Of those, pedestrians whose plan is to cross the road (on a crosswalk or mid-block).
    pub crossers: usize,
    /// Of those, members of idle groups.
    pub group_members: usize,
    /// Vehicle tracks written.
    pub vehicles: usize,
    /// (pedestrian, frame) pairs with a pose.
    pub pedestrian_rows: usize,
    /// (vehicle, frame) pairs with a box.
    pub vehicle_rows: usize,
    /// Pedestrians with at least one of the vehicle-triggered changes below.
    pub vehicle_triggered: usize,
    /// Ready to cross but held at the curb by a vehicle (≥ 0.4 s).
    pub waited_for_vehicle: usize,
    /// Started crossing after having waited for a vehicle (it passed or stopped).
    pub started_after_vehicle: usize,
    /// Of those, started because a vehicle was stopping for them.
    pub started_on_yield: usize,
    /// Sped up on the road because of an approaching vehicle.
    pub sped_up: usize,
    /// Stepped back to the curb because of a vehicle.
    pub stepped_back: usize,
    /// Stopped on the road to let a vehicle pass.
    pub hesitated: usize,
    /// Pedestrians who started a crossing.
    pub crossings: usize,
    /// Of those, without stopping at the curb (the road looked clear on approach).
    #[serde(default)]
    pub rolling_crossings: usize,
    /// Of those, mid-block (not on a crosswalk).
    pub jaywalk_crossings: usize,
    /// Vehicles that slowed below 3 m/s to yield at a crosswalk.
    pub yielding_vehicles: usize,
    /// Vehicles with a courteous driver.
    pub courteous_vehicles: usize,
}

impl InteractionStats {
    /// Adds `other` to `self`.
    pub fn merge(&mut self, o: &Self) {
        self.scenes += o.scenes;
        self.frames += o.frames;
        self.pedestrians += o.pedestrians;
        self.crossers += o.crossers;
        self.group_members += o.group_members;
        self.vehicles += o.vehicles;
        self.pedestrian_rows += o.pedestrian_rows;
        self.vehicle_rows += o.vehicle_rows;
        self.vehicle_triggered += o.vehicle_triggered;
        self.waited_for_vehicle += o.waited_for_vehicle;
        self.started_after_vehicle += o.started_after_vehicle;
        self.started_on_yield += o.started_on_yield;
        self.sped_up += o.sped_up;
        self.stepped_back += o.stepped_back;
        self.hesitated += o.hesitated;
        self.crossings += o.crossings;
        self.rolling_crossings += o.rolling_crossings;
        self.jaywalk_crossings += o.jaywalk_crossings;
        self.yielding_vehicles += o.yielding_vehicles;
        self.courteous_vehicles += o.courteous_vehicles;
    }

    fn add_pedestrian(&mut self, kind: pedestrians::PedKind, e: &pedestrians::Events) {
        use pedestrians::PedKind;
        let n = |b: bool| b as usize;
        self.crossers += n(matches!(kind, PedKind::Crosser | PedKind::Jaywalker));
        self.group_members += n(kind == PedKind::Group);
        self.vehicle_triggered += n(e.vehicle_triggered());
        self.waited_for_vehicle += n(e.waited);
        self.started_after_vehicle += n(e.started_after);
        self.started_on_yield += n(e.started_on_yield);
        self.sped_up += n(e.sped_up);
        self.stepped_back += n(e.stepped_back);
        self.hesitated += n(e.hesitated);
        self.crossings += n(e.crossed);
        self.rolling_crossings += n(e.rolled);
        self.jaywalk_crossings += n(e.jaywalked);
    }
}

impl fmt::Display for InteractionStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pct = |n: usize| {
            if self.pedestrians == 0 {
                0.0
            } else {
                100.0 * n as f64 / self.pedestrians as f64
            }
        };
        writeln!(
            f,
            "{} scenes, {} frames: {} pedestrians ({} pose rows; {} crossers, {} in idle groups), {} vehicles ({} box rows, {} courteous, {} yielded)",
            self.scenes,
            self.frames,
            self.pedestrians,
            self.pedestrian_rows,
            self.crossers,
            self.group_members,
            self.vehicles,
            self.vehicle_rows,
            self.courteous_vehicles,
            self.yielding_vehicles
        )?;
        writeln!(
            f,
            "crossings started: {} ({:.1} % of pedestrians), {} of them mid-block, {} without stopping at the curb (clear road)",
            self.crossings,
            pct(self.crossings),
            self.jaywalk_crossings,
            self.rolling_crossings
        )?;
        writeln!(
            f,
            "vehicle-triggered changes of motion: {} pedestrians ({:.1} %)",
            self.vehicle_triggered,
            pct(self.vehicle_triggered)
        )?;
        for (name, n) in [
            ("waited at the curb for a vehicle", self.waited_for_vehicle),
            ("started after waiting", self.started_after_vehicle),
            (
                "  of which a vehicle stopped for them",
                self.started_on_yield,
            ),
            ("sped up on the road", self.sped_up),
            ("stepped back to the curb", self.stepped_back),
            ("hesitated on the road", self.hesitated),
        ] {
            writeln!(f, "  {name:<40} {n:>7} ({:.1} %)", pct(n))?;
        }
        Ok(())
    }
}

/// splitmix64: a bijective 64-bit mixer.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of scene `index` of a set with master seed `seed`.
pub fn scene_seed(seed: u64, index: usize) -> u64 {
    splitmix64(seed ^ splitmix64(index as u64 ^ 0x5EED_0F5C_E4E5_0000))
}

/// Independent random streams of one scene.
mod stream {
    pub const STREET: u64 = 0;
    pub const TRAFFIC: u64 = 1;
    pub const PEDESTRIANS: u64 = 2;
    pub const NOISE: u64 = 4;
    pub const DROPOUT: u64 = 5;
}

fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Generates scene `index` of the set described by `cfg` (id `synth-{index:06}`, source
/// `synthetic`, no split) and its interaction statistics. Deterministic in (`cfg.seed`,
/// `index`) and the other parameters; `cfg.scenes` is not used.
///
/// # Panics
/// If the parameters do not pass [`SynthConfig::validate`] (check first to get an error).
pub fn generate_scene(cfg: &SynthConfig, index: usize) -> (Scene, InteractionStats) {
    if let Err(e) = (SynthConfig {
        scenes: cfg.scenes.max(1),
        ..cfg.clone()
    })
    .validate()
    {
        panic!("generate_scene: {e}");
    }
    let seed = scene_seed(cfg.seed, index);
    let (mut world, _) = build_world(cfg, seed);
    let initial = (cfg.effect_horizon_s > 0.0).then(|| world.clone());
    world.run();
    let effects = initial.map(|w| {
        let horizon = effect_horizon_frames(cfg);
        (horizon, w.vehicle_effects(&world, cfg, horizon))
    });
    world.into_scene(
        cfg,
        format!("synth-{index:06}"),
        &mut sim::Xoshiro::new(seed, stream::NOISE),
        &mut sim::Xoshiro::new(seed, stream::DROPOUT),
        effects,
    )
}

/// The initial world of the scene with seed `seed` (street, pedestrians, vehicle arrivals),
/// and the per-lane arrival rates.
pub(crate) fn build_world(cfg: &SynthConfig, seed: u64) -> (sim::World, Vec<f64>) {
    let street = street::Street::random(&mut rng_for(seed, stream::STREET));
    let mut traffic = rng_for(seed, stream::TRAFFIC);
    let level = traffic.random_range(0.5..1.5);
    let rates: Vec<f64> = (0..street.lanes.len())
        .map(|_| cfg.vehicles_per_lane_per_s * level * traffic.random_range(0.7..1.3))
        .collect();
    let peds = pedestrians::populate(&street, cfg, &mut rng_for(seed, stream::PEDESTRIANS));
    let initial = sim::initial_traffic(&mut traffic, &street, &rates, cfg.courteous_prob);
    let arrivals = sim::draw_arrivals(
        &mut traffic,
        street.lanes.len(),
        &rates,
        -sim::WARMUP,
        cfg.duration_s,
        cfg.courteous_prob,
    );
    (
        sim::World::new(street, cfg.duration_s, initial, arrivals, peds, sim::WARMUP),
        rates,
    )
}

/// The frames of the vehicle-effect horizon: `effect_horizon_s` at `fps`, rounded.
pub fn effect_horizon_frames(cfg: &SynthConfig) -> usize {
    (cfg.effect_horizon_s * cfg.fps).round() as usize
}

/// Generates the `cfg.scenes` scenes of a set and writes them as a native scene set at
/// `out` (see [`crate::format`]), returning the set's statistics.
///
/// Shards of `opts.scenes_per_shard` scenes are generated and written in parallel (rayon),
/// shard `k` holding scenes `k · scenes_per_shard ..`, so memory stays bounded by a few
/// shards whatever the set size; the files are byte-identical for the same parameters,
/// whatever the thread count. On any error nothing is left at `out`. The bodies are made in
/// the SPEC §1 skeleton and written in `opts.skeleton` ([`Skeleton::from_mrt`]).
pub fn generate_set(cfg: &SynthConfig, out: &Path, opts: WriteOptions) -> Result<InteractionStats> {
    cfg.validate()?;
    if opts.scenes_per_shard == 0 {
        return Err(Error::Invalid("scenes_per_shard must be at least 1".into()));
    }
    let per = opts.scenes_per_shard;
    let shards = cfg.scenes.div_ceil(per);
    let skeleton = opts.skeleton;
    let writer = SceneSetWriter::create(out, opts)?;
    let per_shard = (0..shards)
        .into_par_iter()
        .map(|k| -> Result<InteractionStats> {
            let mut stats = InteractionStats::default();
            let scenes: Vec<Scene> = (k * per..((k + 1) * per).min(cfg.scenes))
                .map(|i| {
                    let (mut scene, st) = generate_scene(cfg, i);
                    stats.merge(&st);
                    if skeleton != Skeleton::Mrt {
                        for p in scene
                            .pedestrians
                            .iter_mut()
                            .flat_map(|t| t.poses.iter_mut().flatten())
                        {
                            *p = skeleton.from_mrt(p);
                        }
                    }
                    scene
                })
                .collect();
            writer.write_shard(k, &scenes)?;
            Ok(stats)
        })
        .collect::<Result<Vec<_>>>()?;
    writer.finish()?;
    let mut total = InteractionStats::default();
    for s in &per_shard {
        total.merge(s);
    }
    Ok(total)
}
