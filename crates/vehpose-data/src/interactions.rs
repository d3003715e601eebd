//! What the vehicles did to the pedestrians of a scene, where the scene's maker knows it
//! (issue 30): the interaction events the synthetic generator logs, and the **vehicle
//! effect** — per pedestrian and frame, how far the pedestrian's pelvis over the next
//! second is from where it would have been had the vehicles vanished at that frame (the
//! generator's counterfactual replay), and which vehicle, removed alone, moves it most.
//! Importers of real logs leave both empty: nobody knows a real pedestrian's other future.
//!
//! Stored in the native scene format as two optional tables (`events/`, `vehicle_effects/`;
//! see [`crate::format`]); sets without them read as having no events and no effects.

use serde::{Deserialize, Serialize};

/// What a pedestrian did because of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// Stood at the curb while the vehicle blocked the crossing (≥ 0.4 s after looking).
    WaitedAtCurb,
    /// Started to cross after waiting, because the vehicle stopped for them.
    CrossedOnYield,
    /// Walked back to the curb from the road, yielding to the vehicle.
    SteppedBack,
    /// Stopped on the road, mid-crossing, to let the vehicle pass.
    StoppedOnRoad,
    /// Sped up to get across before the vehicle.
    Hurried,
}

impl EventKind {
    /// Every kind, in report order.
    pub const ALL: [EventKind; 5] = [
        EventKind::WaitedAtCurb,
        EventKind::CrossedOnYield,
        EventKind::SteppedBack,
        EventKind::StoppedOnRoad,
        EventKind::Hurried,
    ];

    /// Kebab-case name, as stored.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::WaitedAtCurb => "waited-at-curb",
            EventKind::CrossedOnYield => "crossed-on-yield",
            EventKind::SteppedBack => "stepped-back",
            EventKind::StoppedOnRoad => "stopped-on-road",
            EventKind::Hurried => "hurried",
        }
    }

    /// The kind named `s` ([`EventKind::name`]).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One interaction event: pedestrian `pedestrian` did `kind` because of `vehicle` (a track
/// id of the scene; `None` when the vehicle never entered the recorded stretch) from
/// `start_us` to `end_us` (inclusive; equal for an instant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InteractionEvent {
    pub pedestrian: String,
    pub kind: EventKind,
    pub vehicle: Option<String>,
    pub start_us: i64,
    pub end_us: i64,
}

/// The vehicle effect on one pedestrian from one frame on.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectEntry {
    pub pedestrian: String,
    /// The frame (of the scene's time base) at which the vehicles are removed: the last
    /// observed frame of a sample whose forecast starts after it.
    pub frame: usize,
    /// Per future frame `frame + 1 ..= frame + horizon`: the pelvis with the vehicles minus
    /// the pelvis without them (m, world frame, noise-free).
    pub delta: Vec<[f64; 3]>,
    /// The vehicle whose removal alone moves the pelvis most at the last horizon, and by how
    /// much (m); `None` when no single vehicle was replayed (the joint effect is below
    /// [`CAUSE_REPLAY_M`]) or the vehicle has no track in the scene.
    pub cause: Option<String>,
    pub cause_m: f64,
}

impl EffectEntry {
    /// Length of the effect at the last horizon (m).
    pub fn last_m(&self) -> f64 {
        self.delta.last().map_or(0.0, norm3)
    }
}

/// Joint effects below this at the last horizon (m) get no one-vehicle-at-a-time replays.
pub const CAUSE_REPLAY_M: f64 = 0.05;

/// The vehicle effects of a scene: for every pedestrian at every frame with `horizon`
/// future frames in the scene, the effect; entries are kept only where it is not zero, so a
/// pedestrian and frame without an entry had none.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleEffects {
    /// Future frames per entry.
    pub horizon: usize,
    /// Sorted by pedestrian (scene track order), then frame.
    pub entries: Vec<EffectEntry>,
}

/// A pedestrian's vehicle effect from one frame on, as a sample takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectAt {
    /// Per future frame (the first `frames` of the horizon): with minus without (m).
    pub delta: Vec<[f64; 3]>,
    pub cause: Option<String>,
    pub cause_m: f64,
}

impl VehicleEffects {
    /// The effect on `pedestrian` (its track id) over the `frames` frames after `frame`,
    /// zero where no entry was stored; `None` when `frames` exceeds the stored horizon.
    pub fn at(&self, pedestrian: &str, frame: usize, frames: usize) -> Option<EffectAt> {
        if frames > self.horizon {
            return None;
        }
        let found = self
            .entries
            .iter()
            .find(|e| e.frame == frame && e.pedestrian == pedestrian);
        Some(match found {
            Some(e) => EffectAt {
                delta: e.delta[..frames].to_vec(),
                cause: e.cause.clone(),
                cause_m: e.cause_m,
            },
            None => EffectAt {
                delta: vec![[0.0; 3]; frames],
                cause: None,
                cause_m: 0.0,
            },
        })
    }
}

/// What a scene's maker knows of its vehicles' part in the pedestrians' motion.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Interactions {
    pub events: Vec<InteractionEvent>,
    /// `None`: not known (every imported scene); `Some`: computed by counterfactual replay.
    pub effects: Option<VehicleEffects>,
}

impl Interactions {
    /// Whether there is nothing (no events and no effects).
    pub fn is_empty(&self) -> bool {
        self.events.is_empty() && self.effects.is_none()
    }

    /// Keeps what refers to the tracks of `scene` only (a pedestrian's events and effects
    /// go with its track; a vehicle that went is no longer named).
    pub fn retain_tracks_of(&mut self, scene: &crate::scene::Scene) {
        let peds: std::collections::HashSet<&str> =
            scene.pedestrians.iter().map(|t| t.id.as_str()).collect();
        let vehs: std::collections::HashSet<&str> =
            scene.vehicles.iter().map(|t| t.id.as_str()).collect();
        let gone = |v: &mut Option<String>| {
            if v.as_deref().is_some_and(|v| !vehs.contains(v)) {
                *v = None;
            }
        };
        self.events.retain(|e| peds.contains(e.pedestrian.as_str()));
        self.events.iter_mut().for_each(|e| gone(&mut e.vehicle));
        if let Some(fx) = &mut self.effects {
            fx.entries.retain(|e| peds.contains(e.pedestrian.as_str()));
            fx.entries.iter_mut().for_each(|e| gone(&mut e.cause));
        }
    }
}

pub(crate) fn norm3(d: &[f64; 3]) -> f64 {
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}
