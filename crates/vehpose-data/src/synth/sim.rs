//! The simulation loop on a fixed internal step and the assembly of the output scene at any
//! frame rate.
//!
//! The world runs from a short warm-up start ([`WARMUP`] before t = 0, with traffic already
//! placed along the lanes and pedestrians moved along their plans, so that queues, yields
//! and curb waits are under way at t = 0) to the end of the window, in
//! steps of [`DT`]. Each step: vehicles enter their lanes (Poisson arrivals, delayed while
//! the lane entry is occupied), pedestrians whose spawn time has come appear, vehicles move
//! (seeing the pedestrians' state at the start of the step), then pedestrians move (seeing
//! the vehicles' new positions). From t = 0 on, every living agent's state is recorded per
//! step; output frames are interpolated between the two steps around their time, so the
//! same seed gives the same motion at every output rate.

use super::body::BodySample;
use super::pedestrians::{Ped, StepCtx};
use super::street::Street;
use super::vehicles::{ENTRY_RUN_IN, PedView, Vehicle, VehicleSpec, entry_speed, step_vehicles};
use super::{InteractionStats, SynthConfig};
use crate::geometry::VehicleBox;
use crate::interactions::{
    CAUSE_REPLAY_M, EffectEntry, InteractionEvent, Interactions, VehicleEffects, norm3,
};
use crate::scene::{PedestrianTrack, Scene, VehicleTrack};
use crate::skeleton::ROOT;
use crate::skeleton::{NUM_JOINTS, Pose};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// xoshiro256++ (Blackman and Vigna): a small, fast generator for the measurement noise and
/// dropouts, the bulk of the random numbers of a scene. Seeded by splitmix64.
#[derive(Clone, Debug)]
pub(crate) struct Xoshiro([u64; 4]);

impl Xoshiro {
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut z = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Xoshiro([next(), next(), next(), next()])
    }
}

impl rand::RngCore for Xoshiro {
    #[inline]
    fn next_u64(&mut self) -> u64 {
        let s = &mut self.0;
        let r = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        r
    }

    #[inline]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let v = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
}

/// Internal simulation step (s).
pub(crate) const DT: f64 = 0.04;
/// Warm-up before the window (s): traffic placed at its start settles into queues and
/// yields, pedestrians into their waits.
pub(crate) const WARMUP: f64 = 8.0;

/// Which vehicles a replay takes away.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Removal {
    /// None: the replay must give the recorded world back, bit for bit (a test).
    #[allow(dead_code)]
    None,
    /// Every vehicle on the road and every one yet to arrive.
    All,
    /// The vehicle of this arrival order alone.
    One(usize),
}

/// Vehicles within this street distance (m) of an affected pedestrian are replayed one at
/// a time to find the cause.
const CAUSE_RADIUS_M: f64 = 60.0;

/// A vehicle effect before the output ids are known: pedestrian `ped` (index in the world),
/// from output frame `frame`, the vehicle of arrival order `cause`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RawEffect {
    pub ped: usize,
    pub frame: usize,
    pub delta: Vec<[f64; 3]>,
    pub cause: Option<usize>,
    pub cause_m: f64,
}

/// `a − c`.
fn sub3(a: &[f64; 3], c: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i] - c[i])
}

/// The noise-free pelvis of `p` at output frames `f + 1 ..= f + horizon` (`at` gives their
/// steps). A factual pedestrian (`past` = `None`) must be recorded at frame `f` and every one
/// of them; a replay's (`past` = the factual pedestrian and the step the replay starts after)
/// takes the steps up to the branch from the factual one and holds its last state once it
/// has left the street.
fn pelvis_track(
    p: &Ped,
    street: &Place,
    cfg: &SynthConfig,
    at: &[(usize, f64)],
    f: usize,
    horizon: usize,
    past: Option<(&Ped, i64)>,
) -> Option<Vec<[f64; 3]>> {
    let state = |k: usize| -> Option<BodySample> {
        match past {
            None => k
                .checked_sub(p.rec_first)
                .and_then(|i| p.rec.get(i))
                .copied(),
            Some((fact, kb)) if k as i64 <= kb => k
                .checked_sub(fact.rec_first)
                .and_then(|i| fact.rec.get(i))
                .copied(),
            // The replay's own recording starts at the step after the branch.
            Some((fact, kb)) if p.rec.is_empty() => (kb as usize)
                .checked_sub(fact.rec_first)
                .and_then(|i| fact.rec.get(i))
                .copied(),
            Some(_) => k
                .checked_sub(p.rec_first)
                .and_then(|i| p.rec.get(i))
                .or(p.rec.last())
                .copied(),
        }
    };
    let sample = |(k, w): (usize, f64)| -> Option<BodySample> {
        let a = state(k)?;
        if w == 0.0 {
            return Some(a);
        }
        Some(a.lerp(&state(k + 1)?, w))
    };
    if past.is_none() {
        sample(at[f])?;
    }
    let mut pose = [[0.0; 3]; NUM_JOINTS];
    (f + 1..=f + horizon)
        .map(|g| {
            let st = sample(at[g])?;
            p.body.pose(
                &st,
                g as f64 / cfg.fps,
                street.0,
                street.1,
                street.2,
                &mut pose,
            );
            Some(pose[ROOT])
        })
        .collect()
}

/// Where a street lies in the world: cos and sin of its yaw, and its offset.
type Place = (f64, f64, [f64; 3]);

/// A vehicle that will enter a lane.
#[derive(Clone, Debug)]
pub(crate) struct Arrival {
    pub time: f64,
    pub spec: VehicleSpec,
}

/// The state of one synthetic scene. A clone is a replay that goes on from the same state
/// (every pedestrian draws its own random numbers, [`Ped::rng`]).
#[derive(Clone)]
pub(crate) struct World {
    pub street: Street,
    pub duration: f64,
    /// Last step index (t = k · DT); recording starts at k = 0.
    pub k_end: i64,
    /// The next step to run.
    k: i64,
    pub vehicles: Vec<Vehicle>,
    /// Pending arrivals per lane, in time order, and the next one to place.
    pub arrivals: Vec<Vec<Arrival>>,
    next_arrival: Vec<usize>,
    /// Vehicles that have left after being recorded.
    pub finished: Vec<Vehicle>,
    spawned_vehicles: usize,
    /// Pedestrians in spawn-time order.
    pub peds: Vec<Ped>,
    next_ped: usize,
    views: Vec<PedView>,
    snaps: Vec<[f64; 3]>,
    order: Vec<usize>,
}

impl World {
    /// A world with the given agents, simulated from `warmup` seconds before t = 0.
    pub fn new(
        street: Street,
        duration: f64,
        vehicles: Vec<Vehicle>,
        arrivals: Vec<Vec<Arrival>>,
        mut peds: Vec<Ped>,
        warmup: f64,
    ) -> Self {
        // Pedestrians due before the warm-up start are moved along their plans to where
        // they are at the start (only walking and pausing happen that early).
        let start = -warmup.max(0.0);
        peds.retain_mut(|p| {
            if p.spawn_time < start {
                let skip = start - p.spawn_time;
                p.spawn_time = start;
                p.fast_forward(skip, &street)
            } else {
                true
            }
        });
        peds.sort_by(|a, b| a.spawn_time.total_cmp(&b.spawn_time));
        let k_start = (start / DT).floor() as i64;
        let k_end = (duration / DT - 1e-9).ceil() as i64;
        let n_lanes = street.lanes.len();
        let mut arrivals = arrivals;
        arrivals.resize(n_lanes, Vec::new());
        World {
            street,
            duration,
            k_end,
            k: k_start,
            spawned_vehicles: vehicles.len(),
            vehicles,
            finished: Vec::new(),
            order: Vec::new(),
            arrivals,
            next_arrival: vec![0; n_lanes],
            views: Vec::with_capacity(peds.len()),
            snaps: Vec::with_capacity(peds.len()),
            peds,
            next_ped: 0,
        }
    }

    /// Runs the whole simulation (what is left of it).
    pub fn run(&mut self) {
        while self.begin_step() {
            self.end_step();
        }
    }

    /// The first half of step `k`: arrivals and spawns at its time, then the recording of
    /// its state (from k = 0 on). False past the end.
    fn begin_step(&mut self) -> bool {
        let k = self.k;
        if k > self.k_end {
            return false;
        }
        let steps = (self.k_end + 1).max(0) as usize;
        self.spawn(k as f64 * DT, steps);
        if k >= 0 {
            self.record(k as usize);
        }
        true
    }

    /// The second half of step `k`: the motion from it to the next.
    fn end_step(&mut self) {
        if self.k < self.k_end {
            self.step(self.k as f64 * DT);
        }
        self.k += 1;
    }

    /// A replay from now on (between the two halves of a step: this step's state is
    /// recorded, its motion not yet run) with the vehicles of `removal` taken away; its
    /// recordings start empty (the past is this world's).
    fn branch(&mut self, removal: Removal) -> World {
        let peds: Vec<Vec<BodySample>> = self
            .peds
            .iter_mut()
            .map(|p| std::mem::take(&mut p.rec))
            .collect();
        let vehs: Vec<Vec<f64>> = self
            .vehicles
            .iter_mut()
            .map(|v| std::mem::take(&mut v.rec))
            .collect();
        let finished = std::mem::take(&mut self.finished);
        let mut b = self.clone();
        for (p, rec) in self.peds.iter_mut().zip(peds) {
            p.rec = rec;
        }
        for (v, rec) in self.vehicles.iter_mut().zip(vehs) {
            v.rec = rec;
        }
        self.finished = finished;
        match removal {
            Removal::All => {
                b.vehicles.clear();
                b.arrivals.iter_mut().for_each(Vec::clear);
            }
            Removal::One(order) => b.vehicles.retain(|v| v.order != order),
            Removal::None => {}
        }
        b
    }

    /// Runs a branch made at step `k` (see [`World::branch`]) until step `k_stop` is
    /// recorded.
    fn run_branch_to(&mut self, k_stop: i64) {
        self.end_step();
        while self.k <= k_stop && self.begin_step() {
            self.end_step();
        }
    }

    /// The vehicle effects of the scene that `self` (the initial world, not yet run) gives
    /// and `factual` (the same world, run to its end): for every output frame with `horizon`
    /// frames after it in the scene and every pedestrian whose (noise-free) pose is known
    /// over those frames, the pelvis in `factual` minus the pelvis in a replay from that
    /// frame without vehicles; where that is at least [`CAUSE_REPLAY_M`] at the last horizon,
    /// a replay without each nearby vehicle alone names the one that matters most. Entries
    /// with a zero effect are left out.
    pub fn vehicle_effects(
        mut self,
        factual: &World,
        cfg: &SynthConfig,
        horizon: usize,
    ) -> Vec<RawEffect> {
        let n_frames = frame_count(cfg.duration_s, cfg.fps);
        let at = frame_steps(n_frames, cfg.fps);
        let mut out = Vec::new();
        if horizon == 0 || n_frames <= horizon {
            return out;
        }
        // The step after which the vehicles go, per branch frame: the first step at or after
        // the frame, so the frame's own pose is the factual one.
        let branch_step = |f: usize| {
            let (k, w) = at[f];
            k as i64 + i64::from(w > 0.0)
        };
        let last_step = |f: usize| {
            let (k, w) = at[f + horizon];
            k as i64 + i64::from(w > 0.0)
        };
        let mut f = 0;
        while self.begin_step() {
            while f + horizon < n_frames && branch_step(f) == self.k {
                self.effects_at(factual, cfg, &at, f, horizon, last_step(f), &mut out);
                f += 1;
            }
            if f + horizon >= n_frames {
                break;
            }
            self.end_step();
        }
        out
    }

    /// The effects of frame `f` (this world is between the halves of its branch step).
    #[allow(clippy::too_many_arguments)]
    fn effects_at(
        &mut self,
        factual: &World,
        cfg: &SynthConfig,
        at: &[(usize, f64)],
        f: usize,
        horizon: usize,
        k_stop: i64,
        out: &mut Vec<RawEffect>,
    ) {
        let k_branch = self.k;
        let street = &(self.street.cos_yaw, self.street.sin_yaw, self.street.offset);
        // The pedestrians with a known future: their factual pelvis per future frame.
        let truth: Vec<(usize, Vec<[f64; 3]>)> = factual
            .peds
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((i, pelvis_track(p, street, cfg, at, f, horizon, None)?)))
            .collect();
        if truth.is_empty() {
            return;
        }
        let mut b = self.branch(Removal::All);
        b.run_branch_to(k_stop);
        let mut entries: Vec<RawEffect> = Vec::new();
        for (i, fact) in &truth {
            let past = (&factual.peds[*i], k_branch);
            let Some(cf) = pelvis_track(&b.peds[*i], street, cfg, at, f, horizon, Some(past))
            else {
                continue;
            };
            let delta: Vec<[f64; 3]> = fact.iter().zip(&cf).map(|(a, c)| sub3(a, c)).collect();
            if delta.iter().any(|d| d.iter().any(|x| x.abs() > 1e-9)) {
                entries.push(RawEffect {
                    ped: *i,
                    frame: f,
                    delta,
                    cause: None,
                    cause_m: 0.0,
                });
            }
        }
        // One vehicle at a time, for the pedestrians the vehicles move enough.
        let needs: Vec<usize> = (0..entries.len())
            .filter(|&e| norm3(entries[e].delta.last().expect("horizon ≥ 1")) >= CAUSE_REPLAY_M)
            .collect();
        if !needs.is_empty() {
            let near: Vec<usize> = self
                .vehicles
                .iter()
                .filter(|v| {
                    needs.iter().any(|&e| {
                        let p = &self.peds[entries[e].ped];
                        (v.x() - p.pos[0]).abs() < CAUSE_RADIUS_M
                    })
                })
                .map(|v| v.order)
                .collect();
            for order in near {
                let mut one = self.branch(Removal::One(order));
                one.run_branch_to(k_stop);
                for &e in &needs {
                    let i = entries[e].ped;
                    let past = (&factual.peds[i], k_branch);
                    let Some(cf) =
                        pelvis_track(&one.peds[i], street, cfg, at, f, horizon, Some(past))
                    else {
                        continue;
                    };
                    let fact = &truth.iter().find(|(j, _)| *j == i).expect("known").1;
                    let (a, c) = (fact.last().expect("horizon"), cf.last().expect("horizon"));
                    let m = norm3(&sub3(a, c));
                    if m > entries[e].cause_m {
                        entries[e].cause = Some(order);
                        entries[e].cause_m = m;
                    }
                }
            }
        }
        out.extend(entries);
    }

    fn spawn(&mut self, t: f64, steps: usize) {
        let entry_s = -(self.street.vehicle_half_length + ENTRY_RUN_IN);
        for lane in 0..self.arrivals.len() {
            while let Some(a) = self.arrivals[lane].get(self.next_arrival[lane]) {
                if a.time > t {
                    break;
                }
                let Some(v) = entry_speed(&self.vehicles, lane, entry_s, &a.spec) else {
                    break;
                };
                let mut veh = Vehicle::new(
                    self.spawned_vehicles,
                    a.spec.clone(),
                    &self.street,
                    lane,
                    entry_s,
                    v,
                );
                self.spawned_vehicles += 1;
                veh.rec.reserve(steps.min(600));
                self.vehicles.push(veh);
                self.next_arrival[lane] += 1;
            }
        }
        while let Some(p) = self.peds.get_mut(self.next_ped) {
            if p.spawn_time > t {
                break;
            }
            p.spawned = true;
            p.alive = true;
            self.next_ped += 1;
        }
    }

    fn record(&mut self, k: usize) {
        for p in self.peds.iter_mut().filter(|p| p.alive) {
            if p.rec.is_empty() {
                p.rec_first = k;
                p.rec.reserve((self.k_end as usize + 1).saturating_sub(k));
            }
            let s = p.sample();
            p.rec.push(s);
        }
        for v in self.vehicles.iter_mut().filter(|v| v.alive) {
            if v.rec.is_empty() {
                v.rec_first = k;
            }
            v.rec.push(v.s);
        }
    }

    fn step(&mut self, t: f64) {
        let in_window = t >= 0.0 && t <= self.duration;
        self.views.clear();
        self.snaps.clear();
        for p in &self.peds {
            if p.alive && p.near_road(&self.street) {
                self.views.push(p.view(&self.street));
            }
            self.snaps
                .push([p.pos[0], p.pos[1], if p.alive { 1.0 } else { 0.0 }]);
        }
        step_vehicles(
            &mut self.vehicles,
            &self.street,
            &self.views,
            DT,
            in_window,
            &mut self.order,
        );
        // Vehicles that left: keep the recorded ones for the output, drop the others.
        if self.vehicles.iter().any(|v| !v.alive) {
            let (gone, alive): (Vec<Vehicle>, Vec<Vehicle>) = std::mem::take(&mut self.vehicles)
                .into_iter()
                .partition(|v| !v.alive);
            self.vehicles = alive;
            self.finished
                .extend(gone.into_iter().filter(|v| !v.rec.is_empty()));
        }
        let ctx = StepCtx {
            street: &self.street,
            vehicles: &self.vehicles,
            others: &self.snaps,
            t,
            dt: DT,
            in_window,
        };
        for (i, p) in self.peds.iter_mut().enumerate() {
            p.step(&ctx, i);
        }
    }

    /// The output scene at `fps` with measurement noise and dropouts, its interaction events
    /// and the vehicle `effects` (their horizon in frames and entries) when computed, and
    /// its statistics.
    pub fn into_scene(
        self,
        cfg: &SynthConfig,
        id: String,
        noise_rng: &mut Xoshiro,
        drop_rng: &mut Xoshiro,
        effects: Option<(usize, Vec<RawEffect>)>,
    ) -> (Scene, InteractionStats) {
        let n_frames = frame_count(cfg.duration_s, cfg.fps);
        let timestamps_us: Vec<i64> = (0..n_frames)
            .map(|f| (f as f64 * 1e6 / cfg.fps).round() as i64)
            .collect();
        let at = frame_steps(n_frames, cfg.fps);
        let mut stats = InteractionStats {
            scenes: 1,
            frames: n_frames,
            ..Default::default()
        };
        let (pedestrians, ped_of) =
            self.pedestrian_tracks(cfg, &at, noise_rng, drop_rng, &mut stats);
        stats.pedestrians = pedestrians.len();
        let (vehicles, veh_of) = self.vehicle_tracks(&at, &mut stats);
        stats.vehicles = vehicles.len();
        let ped_id = |i: usize| ped_of[i].map(|t| pedestrians[t].id.clone());
        let veh_id = |o: usize| veh_of.get(&o).map(|&t| vehicles[t].id.clone());
        let us = |t: f64| (t * 1e6).round() as i64;
        let mut events = Vec::new();
        for (i, p) in self.peds.iter().enumerate() {
            let Some(pid) = ped_id(i) else { continue };
            for e in p
                .log
                .iter()
                .filter(|e| e.end >= 0.0 && e.start <= cfg.duration_s)
            {
                events.push(InteractionEvent {
                    pedestrian: pid.clone(),
                    kind: e.kind,
                    vehicle: e.vehicle.and_then(veh_id),
                    start_us: us(e.start.max(0.0)),
                    end_us: us(e.end.min(cfg.duration_s)),
                });
            }
        }
        let effects = effects.map(|(horizon, raw)| {
            let mut entries: Vec<(usize, EffectEntry)> = raw
                .into_iter()
                .filter_map(|r| {
                    let t = ped_of[r.ped]?;
                    Some((
                        t,
                        EffectEntry {
                            pedestrian: pedestrians[t].id.clone(),
                            frame: r.frame,
                            delta: r.delta,
                            cause: r.cause.and_then(veh_id),
                            cause_m: r.cause_m,
                        },
                    ))
                })
                .collect();
            entries.sort_by_key(|(t, e)| (*t, e.frame));
            VehicleEffects {
                horizon,
                entries: entries.into_iter().map(|(_, e)| e).collect(),
            }
        });
        let scene = Scene {
            id,
            source: "synthetic".into(),
            split: None,
            timestamps_us,
            pedestrians,
            vehicles,
            box_tracks: vec![],
            interactions: Interactions { events, effects },
        };
        (scene, stats)
    }

    /// The output tracks of the recorded pedestrians, in spawn order: posed at each frame
    /// step `at`, with noise, then detection gaps; pedestrians left with no pose are dropped.
    /// Adds their rows and events to `stats`. Also gives each pedestrian's output track.
    fn pedestrian_tracks(
        &self,
        cfg: &SynthConfig,
        at: &[(usize, f64)],
        noise_rng: &mut Xoshiro,
        drop_rng: &mut Xoshiro,
        stats: &mut InteractionStats,
    ) -> (Vec<PedestrianTrack>, Vec<Option<usize>>) {
        let p_drop = cfg.dropout_prob / cfg.fps;
        let mut pedestrians = Vec::new();
        let mut track_of = vec![None; self.peds.len()];
        for (i, p) in self.peds.iter().enumerate() {
            if p.rec.is_empty() {
                continue;
            }
            let (mut poses, mut present) = noisy_poses(p, &self.street, cfg, at, noise_rng);
            if present == 0 {
                continue;
            }
            if p_drop > 0.0 {
                drop_gaps(&mut poses, p_drop, cfg.fps, drop_rng);
                present = poses.iter().filter(|p| p.is_some()).count();
                if present == 0 {
                    continue;
                }
            }
            stats.pedestrian_rows += present;
            stats.add_pedestrian(p.kind, &p.events);
            track_of[i] = Some(pedestrians.len());
            pedestrians.push(PedestrianTrack {
                id: format!("ped-{:03}", pedestrians.len()),
                poses,
            });
        }
        (pedestrians, track_of)
    }

    /// The output tracks of the recorded vehicles (finished or not), in arrival order: boxes
    /// at each frame step `at` while on the modelled street; vehicles never on it are
    /// dropped. Adds their rows, yields and courteous drivers to `stats`. Also gives the
    /// output track of each arrival order that has one.
    fn vehicle_tracks(
        &self,
        at: &[(usize, f64)],
        stats: &mut InteractionStats,
    ) -> (Vec<VehicleTrack>, std::collections::HashMap<usize, usize>) {
        let mut vehicles = Vec::new();
        let mut track_of = std::collections::HashMap::new();
        let mut all: Vec<&Vehicle> = self.finished.iter().chain(self.vehicles.iter()).collect();
        all.sort_by_key(|v| v.order);
        for v in all {
            if v.rec.is_empty() {
                continue;
            }
            let (boxes, present) = vehicle_boxes(v, &self.street, at);
            if present == 0 {
                continue;
            }
            stats.vehicle_rows += present;
            if v.yielded_in_window {
                stats.yielding_vehicles += 1;
            }
            if v.spec.courteous {
                stats.courteous_vehicles += 1;
            }
            track_of.insert(v.order, vehicles.len());
            vehicles.push(VehicleTrack {
                id: format!("veh-{:03}", vehicles.len()),
                category: Some(v.spec.kind.name().to_string()),
                boxes,
            });
        }
        (vehicles, track_of)
    }
}

/// The (internal step, weight towards the next step) of each of `n_frames` output frames at
/// `fps`; weights within 1e-9 of a step snap to it, so frames on a step are exact.
fn frame_steps(n_frames: usize, fps: f64) -> Vec<(usize, f64)> {
    (0..n_frames)
        .map(|f| {
            let kf = f as f64 / fps / DT;
            let mut k = kf.floor();
            let mut w = kf - k;
            if w > 1.0 - 1e-9 {
                k += 1.0;
                w = 0.0;
            } else if w < 1e-9 {
                w = 0.0;
            }
            (k as usize, w)
        })
        .collect()
}

/// The body sample between steps `k` and `k + 1` at weight `w` of a recording starting at
/// step `first`; `None` outside the recording.
fn sample_at(rec: &[BodySample], first: usize, k: usize, w: f64) -> Option<BodySample> {
    let i = k.checked_sub(first)?;
    let a = rec.get(i)?;
    if w == 0.0 {
        return Some(*a);
    }
    let b = rec.get(i + 1)?;
    Some(a.lerp(b, w))
}

/// Pedestrian `p`'s world pose at each frame step `at` (`None` outside its recording), with
/// Gaussian joint noise of `cfg.noise_m`, and the number of frames with a pose.
fn noisy_poses(
    p: &Ped,
    street: &Street,
    cfg: &SynthConfig,
    at: &[(usize, f64)],
    noise_rng: &mut Xoshiro,
) -> (Vec<Option<Pose>>, usize) {
    let mut poses: Vec<Option<Pose>> = Vec::with_capacity(at.len());
    let mut present = 0usize;
    for (f, &(k, w)) in at.iter().enumerate() {
        let Some(st) = sample_at(&p.rec, p.rec_first, k, w) else {
            poses.push(None);
            continue;
        };
        let mut pose = [[0.0; 3]; NUM_JOINTS];
        let t = f as f64 / cfg.fps;
        p.body.pose(
            &st,
            t,
            street.cos_yaw,
            street.sin_yaw,
            street.offset,
            &mut pose,
        );
        if cfg.noise_m > 0.0 {
            for j in pose.iter_mut() {
                for c in j.iter_mut() {
                    let n: f64 = StandardNormal.sample(noise_rng);
                    *c += cfg.noise_m * n;
                }
            }
        }
        poses.push(Some(pose));
        present += 1;
    }
    (poses, present)
}

/// Short detection gaps: each frame with a pose starts, with probability `p_drop`, a gap of
/// 0.08–0.25 s (at least one frame) at `fps`.
fn drop_gaps(poses: &mut [Option<Pose>], p_drop: f64, fps: f64, drop_rng: &mut Xoshiro) {
    let n_frames = poses.len();
    let mut f = 0;
    while f < n_frames {
        if poses[f].is_some() && drop_rng.random::<f64>() < p_drop {
            let len = ((drop_rng.random_range(0.08..0.25) * fps).round() as usize).max(1);
            for slot in poses.iter_mut().skip(f).take(len) {
                *slot = None;
            }
            f += len;
        } else {
            f += 1;
        }
    }
}

/// Vehicle `v`'s world box at each frame step `at` while its centre is on the modelled
/// street (`None` elsewhere), and the number of frames with a box.
fn vehicle_boxes(
    v: &Vehicle,
    street: &Street,
    at: &[(usize, f64)],
) -> (Vec<Option<VehicleBox>>, usize) {
    let origin = street.offset;
    let mut boxes: Vec<Option<VehicleBox>> = Vec::with_capacity(at.len());
    let mut present = 0usize;
    let heading = crate::geometry::wrap_angle(
        street.yaw
            + if v.dir > 0.0 {
                0.0
            } else {
                std::f64::consts::PI
            },
    );
    for &(k, w) in at {
        let s = k.checked_sub(v.rec_first).and_then(|i| {
            let a = *v.rec.get(i)?;
            if w == 0.0 {
                Some(a)
            } else {
                v.rec.get(i + 1).map(|b| a + (b - a) * w)
            }
        });
        match s {
            Some(s) if s.abs() <= street.vehicle_half_length => {
                let c = street.to_world(v.dir * s, v.y);
                boxes.push(Some(VehicleBox {
                    center: [c[0], c[1], origin[2] + v.spec.height / 2.0],
                    length: v.spec.length,
                    width: v.spec.width,
                    height: v.spec.height,
                    heading,
                }));
                present += 1;
            }
            _ => boxes.push(None),
        }
    }
    (boxes, present)
}

/// Number of output frames of a `duration` s scene at `fps`: frames at 0, 1/fps, … ≤ duration.
pub(crate) fn frame_count(duration: f64, fps: f64) -> usize {
    (duration * fps + 1e-9).floor() as usize + 1
}

/// Poisson vehicle arrivals per lane over [`start`, `end`) at `rate` (veh/s), each with a
/// random vehicle.
pub(crate) fn draw_arrivals<R: Rng>(
    rng: &mut R,
    lanes: usize,
    rates: &[f64],
    start: f64,
    end: f64,
    courteous_prob: f64,
) -> Vec<Vec<Arrival>> {
    (0..lanes)
        .map(|l| {
            let mut out = Vec::new();
            let rate = rates[l];
            if rate <= 0.0 {
                return out;
            }
            let mut t = start;
            loop {
                t += headway(rng, rate);
                if t >= end {
                    break;
                }
                out.push(Arrival {
                    time: t,
                    spec: VehicleSpec::random(rng, courteous_prob),
                });
            }
            out
        })
        .collect()
}

/// A time gap between arrivals at `rate` (veh/s): shifted exponential, ≥ 0.8 s.
fn headway<R: Rng>(rng: &mut R, rate: f64) -> f64 {
    let u: f64 = rng.random();
    0.8 - (1.0 - u).ln() / rate
}

/// The traffic already on the road at the warm-up start: per lane, vehicles from the lane
/// end back to the entry, spaced as the arrival process at `rate` would space them at their
/// desired speeds (each at least its headway behind the next).
pub(crate) fn initial_traffic<R: Rng>(
    rng: &mut R,
    street: &Street,
    rates: &[f64],
    courteous_prob: f64,
) -> Vec<Vehicle> {
    let entry = -(street.vehicle_half_length + ENTRY_RUN_IN);
    let end = street.vehicle_half_length + 10.0;
    let mut out = Vec::new();
    for (lane, &rate) in rates.iter().enumerate() {
        if rate <= 0.0 {
            continue;
        }
        // Front of the next vehicle ahead (none yet: the lane end plus a random offset).
        let mut ahead = end + headway(rng, rate) * 10.0;
        let mut ahead_v = f64::INFINITY;
        loop {
            let spec = VehicleSpec::random(rng, courteous_prob);
            let v = spec.v0.min(ahead_v);
            let gap = (headway(rng, rate) * v).max(2.0 + v * spec.headway);
            let front = ahead - gap;
            let s = front - spec.length / 2.0;
            if s < entry {
                break;
            }
            ahead = s - spec.length / 2.0;
            ahead_v = v;
            out.push(Vehicle::new(out.len(), spec, street, lane, s, v));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Encounter, build_world, scene_seed, simulate_encounter};

    /// A replay that keeps every vehicle, made at any step, gives the recorded world back
    /// bit for bit: the counterfactual futures differ by the vehicles alone.
    #[test]
    fn a_replay_with_every_vehicle_kept_is_bit_identical() {
        let cfg = SynthConfig {
            duration_s: 9.0,
            fps: 10.0,
            vehicles_per_lane_per_s: 0.4,
            crosser_fraction: 0.7,
            ..SynthConfig::default()
        };
        let (initial, _) = build_world(&cfg, scene_seed(3, 1));
        let mut factual = initial.clone();
        factual.run();
        let mut stepper = initial;
        let mut compared = 0;
        while stepper.begin_step() {
            if stepper.k % 37 == 5 {
                let kb = stepper.k;
                let mut b = stepper.branch(Removal::None);
                b.run();
                for (p, q) in factual.peds.iter().zip(&b.peds) {
                    if q.rec.is_empty() {
                        assert!(p.rec_first + p.rec.len() <= (kb + 1) as usize);
                        continue;
                    }
                    let from = q.rec_first - p.rec_first;
                    assert_eq!(&p.rec[from..], &q.rec[..], "replay from step {kb}");
                    assert_eq!(p.log, q.log);
                    compared += 1;
                }
            }
            stepper.end_step();
        }
        assert!(compared > 20, "{compared} pedestrian replays compared");
    }

    /// The encounter with its car against the same encounter without it: the effect at the
    /// first frame is exactly the difference of the two pelvis tracks (the replay without
    /// vehicles is the empty-road encounter); a car too far away to matter has none, nor has
    /// the empty road.
    #[test]
    fn the_effect_is_the_difference_to_the_empty_road_and_zero_where_no_vehicle_matters() {
        let base = Encounter {
            courteous: false,
            vehicle_distance_m: 30.0,
            fps: 10.0,
            ..Encounter::default()
        };
        let with = simulate_encounter(&base);
        let without = simulate_encounter(&Encounter {
            with_vehicle: false,
            ..base.clone()
        });
        let fx = with.scene.interactions.effects.as_ref().expect("computed");
        let e = fx.at("ped-000", 0, fx.horizon).expect("horizon");
        let ped = |s: &Scene, f: usize| s.pedestrians[0].poses[f].expect("present")[ROOT];
        for h in 1..=fx.horizon {
            let (a, b) = (ped(&with.scene, h), ped(&without.scene, h));
            for ax in 0..3 {
                assert!(
                    (e.delta[h - 1][ax] - (a[ax] - b[ax])).abs() < 1e-9,
                    "frame {h} axis {ax}: {:?} vs {a:?} − {b:?}",
                    e.delta[h - 1]
                );
            }
        }
        let moved = fx
            .entries
            .iter()
            .map(EffectEntry::last_m)
            .fold(0.0, f64::max);
        assert!(
            moved > 0.1,
            "the assertive car holds the pedestrian back: {moved}"
        );
        assert!(
            fx.entries
                .iter()
                .any(|e| e.cause.as_deref() == Some("veh-000"))
        );
        assert!(
            with.scene
                .interactions
                .events
                .iter()
                .any(|e| e.kind == crate::interactions::EventKind::WaitedAtCurb
                    && e.vehicle.as_deref() == Some("veh-000"))
        );
        let empty = without.scene.interactions.effects.expect("computed");
        assert!(empty.entries.is_empty(), "{:?}", empty.entries.first());
        assert!(without.scene.interactions.events.is_empty());
        let far = simulate_encounter(&Encounter {
            vehicle_distance_m: 300.0,
            ..base
        });
        let far_fx = far.scene.interactions.effects.expect("computed");
        assert!(far_fx.entries.is_empty(), "{:?}", far_fx.entries.first());
    }
}
