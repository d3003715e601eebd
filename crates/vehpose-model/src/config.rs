//! The one serde configuration of the network, with the paper's defaults.

use serde::{Deserialize, Serialize};
use vehpose_data::geometry::CornerGrouping;
use vehpose_data::skeleton::{NUM_BODY_PARTS, Skeleton};

use crate::error::ConfigError;
use crate::inputs::{InputFrame, InputScale, VehicleInput};
use crate::trpe::TrpeConfig;

/// Which network (the paper's Table 3 ablation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// TBIFormer: pedestrians only; vehicles are ignored.
    Tbiformer,
    /// TBIFormer with each vehicle's center as an extra pseudo body part: one row of `L`
    /// tokens per vehicle joins the social self-attention (TRPE treats the center as an agent).
    VehicleCenter,
    /// Vehicle branch with plain cross-attention (no TRPE bias).
    NoTrpe,
    /// The paper's model: vehicle branch + PVI-CA with the extended TRPE.
    Full,
}

impl Variant {
    /// All variants.
    pub const ALL: [Variant; 4] = [
        Variant::Tbiformer,
        Variant::VehicleCenter,
        Variant::NoTrpe,
        Variant::Full,
    ];

    /// Kebab-case name (`tbiformer`, `vehicle-center`, `no-trpe`, `full`).
    pub fn name(self) -> &'static str {
        match self {
            Variant::Tbiformer => "tbiformer",
            Variant::VehicleCenter => "vehicle-center",
            Variant::NoTrpe => "no-trpe",
            Variant::Full => "full",
        }
    }

    /// Parses a kebab-case name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s)
    }

    /// What the variant's network is built from: the one table that says how the variants
    /// differ. Batches, the network and its summary read these flags, never the variant's
    /// name, so a new variant is a new row here (README, "Architecture").
    pub fn capabilities(self) -> Capabilities {
        let (sees_vehicles, vehicle_centers_as_parts, vehicle_branch, pvi_ca_trpe) = match self {
            Variant::Tbiformer => (false, false, false, false),
            Variant::VehicleCenter => (true, true, false, false),
            Variant::NoTrpe => (true, false, true, false),
            Variant::Full => (true, false, true, true),
        };
        Capabilities {
            sees_vehicles,
            vehicle_centers_as_parts,
            vehicle_branch,
            pvi_ca_trpe,
        }
    }

    /// Whether the network has the vehicle encoder and the cross-attention fusion.
    pub fn has_vehicle_branch(self) -> bool {
        self.capabilities().vehicle_branch
    }
}

/// The switches a [`Variant`] is made of (paper §3 and the ablations of Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Capabilities {
    /// The batches carry the sample's vehicles; without it the network sees pedestrians only
    /// (TBIFormer) and any vehicles given to it are dropped.
    pub sees_vehicles: bool,
    /// Each vehicle's center joins the social self-attention as an extra pseudo body part
    /// (one row of `L` tokens per vehicle; TRPE treats the center as an agent).
    pub vehicle_centers_as_parts: bool,
    /// The vehicle encoder (paper Eq. 6) and the pedestrian–vehicle cross-attention fusion.
    pub vehicle_branch: bool,
    /// The fusion's attention is PVI-CA: biased by the extended TRPE between pedestrians and
    /// vehicles (paper Eq. 7); without it, plain cross-attention.
    pub pvi_ca_trpe: bool,
}

/// Configuration of the whole network. Saved as JSON beside every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelConfig {
    /// Network variant.
    pub variant: Variant,
    /// Vehicle corner grouping B_V (vehicle branch only).
    pub grouping: CornerGrouping,
    /// Observed frames `T_in` (positions; `T_in − 1` displacements). Paper: 50; native: 20.
    pub t_in: usize,
    /// Predicted frames `T_out`. Paper: 25; native: 10.
    pub t_out: usize,
    /// DCT coefficients kept on input (`None`: all `T_in − 1`).
    pub dct_in: Option<usize>,
    /// DCT coefficients predicted on output (`None`: all `T_out`).
    pub dct_out: Option<usize>,
    /// Sub-sequence kernel length (TBPM).
    pub kernel: usize,
    /// Model width D.
    pub d_model: usize,
    /// Attention heads.
    pub heads: usize,
    /// Feed-forward width.
    pub d_ff: usize,
    /// TBIFormer (social body interaction) blocks.
    pub encoder_blocks: usize,
    /// Transformer decoder layers.
    pub decoder_layers: usize,
    /// Dropout probability (residual branches).
    pub dropout: f64,
    /// Add the identity encoding (switch off for permutation checks).
    pub identity_encoding: bool,
    /// TRPE distance and bucketing.
    pub trpe: TrpeConfig,
    /// The frame the network sees (`sample`: the paper's; `facing`: turned so that the
    /// pedestrians face +x; `travel`: turned to their direction of travel, or their facing
    /// when they stand). See [`crate::inputs`] for why.
    pub frame: InputFrame,
    /// What the vehicle encoder sees (`paper`: corner-displacement DCT; `relative`: corner
    /// positions relative to the pedestrians).
    pub vehicle_input: VehicleInput,
    /// Divide every input channel by its RMS over the training split (fitted when the run
    /// is created and kept in `input_scale`).
    pub standardize: bool,
    /// The fitted scales (`None` until fitted; unused unless `standardize`).
    pub input_scale: Option<InputScale>,
    /// The decoder's cross-attention reads the vehicle tokens beside the fused pedestrian
    /// tokens (vehicle branch only). The paper's decoder reads the fused tokens alone, so a
    /// vehicle reaches a forecast only through PVI-CA's re-weighting of the pedestrian
    /// tokens; this gives the pedestrian's query a direct look at each vehicle.
    pub decoder_reads_vehicles: bool,
    /// Each decoder query also gets the vehicle context: per vehicle the hand-made summary
    /// of [`crate::inputs::vehicle_context`] (where it is, how it moves, when and how close
    /// it comes), through a small MLP, max-pooled over the vehicles. Any variant that sees
    /// vehicles; not in the paper.
    pub vehicle_context: bool,
    /// The forecast starts from the constant-velocity rollout of each pedestrian: every
    /// joint moves on with the root's mean horizontal velocity over the last observed
    /// frames ([`crate::inputs::root_velocity`]), and the network predicts the correction.
    /// Without it the network predicts the displacements from the last pose (the paper's),
    /// so a network that meets tracks unlike its training ones drifts from their motion;
    /// with it, what it has not learned falls back to constant velocity (issue 29: real
    /// tracks, where the demo's networks placed the pelvis worse than constant velocity).
    pub velocity_prior: bool,
    /// The joint layout of the poses the network reads and writes: it picks the joints of
    /// each TBPM body part and the facing joints. Taken from the training samples when the
    /// run is created; runs written before it was recorded are the SPEC §1 skeleton's.
    pub skeleton: Skeleton,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self::paper(Variant::Full)
    }
}

impl ModelConfig {
    /// The paper's setting (25 fps, 50 → 25 frames, D 128, 8 heads, FFN 1024, 2 blocks).
    pub fn paper(variant: Variant) -> Self {
        Self {
            variant,
            grouping: CornerGrouping::Edges,
            t_in: 50,
            t_out: 25,
            dct_in: None,
            dct_out: None,
            kernel: 10,
            d_model: 128,
            heads: 8,
            d_ff: 1024,
            encoder_blocks: 2,
            decoder_layers: 1,
            dropout: 0.2,
            identity_encoding: true,
            trpe: TrpeConfig::default(),
            frame: InputFrame::Sample,
            vehicle_input: VehicleInput::Paper,
            standardize: false,
            input_scale: None,
            decoder_reads_vehicles: false,
            vehicle_context: false,
            velocity_prior: false,
            skeleton: Skeleton::Mrt,
        }
    }

    /// The native 10 Hz protocol (20 → 10 frames), otherwise the paper's network.
    pub fn native(variant: Variant) -> Self {
        Self {
            t_in: 20,
            t_out: 10,
            ..Self::paper(variant)
        }
    }

    /// A small network that trains in minutes on a CPU (the demo's): D 64, 4 heads, FFN 256,
    /// one TBIFormer block; the paper's kernel and everything else.
    pub fn small(variant: Variant) -> Self {
        Self {
            d_model: 64,
            heads: 4,
            d_ff: 256,
            encoder_blocks: 1,
            decoder_layers: 1,
            dropout: 0.1,
            ..Self::paper(variant)
        }
    }

    /// A small network for tests and quick experiments.
    pub fn tiny(variant: Variant) -> Self {
        Self {
            t_in: 12,
            t_out: 4,
            kernel: 4,
            d_model: 16,
            heads: 2,
            d_ff: 32,
            encoder_blocks: 1,
            decoder_layers: 1,
            ..Self::paper(variant)
        }
    }

    /// Input displacements `T = T_in − 1`.
    pub fn t_disp(&self) -> usize {
        self.t_in - 1
    }

    /// Kept input DCT coefficients.
    pub fn n_in(&self) -> usize {
        self.dct_in.unwrap_or(self.t_disp())
    }

    /// Predicted output DCT coefficients.
    pub fn n_out(&self) -> usize {
        self.dct_out.unwrap_or(self.t_out)
    }

    /// Tokens per body part `L = n_in − kernel + 1`.
    pub fn tokens_per_part(&self) -> usize {
        self.n_in() + 1 - self.kernel
    }

    /// Body parts per pedestrian (5).
    pub fn parts(&self) -> usize {
        NUM_BODY_PARTS
    }

    /// Features per vehicle (or vehicle-center) token.
    pub fn vehicle_features(&self) -> usize {
        self.vehicle_input.features(self.kernel)
    }

    /// Whether the network needs an [`InputScale`] it does not have yet.
    pub fn needs_scale(&self) -> bool {
        self.standardize && self.input_scale.is_none()
    }

    /// Head width.
    pub fn d_head(&self) -> usize {
        self.d_model / self.heads
    }

    /// Checks the invariants; called by `init`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, message: String| Err(ConfigError::new(field, message));
        if self.t_in < 2 {
            return bad("t_in", format!("must be at least 2, not {}", self.t_in));
        }
        if self.t_out < 1 {
            return bad("t_out", "must be at least 1".into());
        }
        if !(1..=self.t_disp()).contains(&self.n_in()) {
            return bad(
                "dct_in",
                format!(
                    "must be in 1..={} (t_in − 1), not {}",
                    self.t_disp(),
                    self.n_in()
                ),
            );
        }
        if !(1..=self.t_out).contains(&self.n_out()) {
            return bad(
                "dct_out",
                format!(
                    "must be in 1..={} (t_out), not {}",
                    self.t_out,
                    self.n_out()
                ),
            );
        }
        if self.kernel == 0 || self.kernel > self.n_in() || self.kernel > self.t_disp() {
            return bad(
                "kernel",
                format!(
                    "must be in 1..={} (the kept input coefficients), not {}",
                    self.n_in(),
                    self.kernel
                ),
            );
        }
        if self.d_model == 0 {
            return bad("d_model", "must be at least 1".into());
        }
        if self.d_ff == 0 {
            return bad("d_ff", "must be at least 1".into());
        }
        if self.heads == 0 || !self.d_model.is_multiple_of(self.heads) {
            return bad(
                "heads",
                format!("must divide d_model ({}), not {}", self.d_model, self.heads),
            );
        }
        let t = &self.trpe;
        if !(1..=256).contains(&t.num_buckets) {
            return bad(
                "trpe.num_buckets",
                format!("must be in 1..=256, not {}", t.num_buckets),
            );
        }
        if !(t.theta.is_finite() && t.theta > 1.0) {
            return bad(
                "trpe.theta",
                format!("must be a finite number above 1, not {}", t.theta),
            );
        }
        if !(t.gamma.is_finite() && t.gamma > 0.0) {
            return bad(
                "trpe.gamma",
                format!("must be finite and positive, not {}", t.gamma),
            );
        }
        if !(t.scale.is_finite() && t.scale > 0.0) {
            return bad(
                "trpe.scale",
                format!("must be finite and positive, not {}", t.scale),
            );
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(
                "dropout",
                format!("must be in [0, 1), not {}", self.dropout),
            );
        }
        if let Some(scale) = &self.input_scale {
            scale.validate(self.n_in(), self.vehicle_input)?;
        }
        Ok(())
    }

    /// Writes the JSON form.
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> std::io::Result<()> {
        let s = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        std::fs::write(path, s)
    }

    /// Reads the JSON form (missing fields take the paper's defaults).
    pub fn load(path: impl AsRef<std::path::Path>) -> std::io::Result<Self> {
        let s = std::fs::read_to_string(path)?;
        serde_json::from_str(&s).map_err(std::io::Error::other)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every variant's switches are coherent: the vehicle branch and the center tokens need
    /// vehicles in the batch, PVI-CA's TRPE needs the branch; and no two variants are alike.
    #[test]
    fn variant_capabilities_are_coherent_and_distinct() {
        for v in Variant::ALL {
            let c = v.capabilities();
            assert!(!c.vehicle_branch || c.sees_vehicles, "{v:?}");
            assert!(!c.vehicle_centers_as_parts || c.sees_vehicles, "{v:?}");
            assert!(!c.pvi_ca_trpe || c.vehicle_branch, "{v:?}");
            assert_eq!(Variant::from_name(v.name()), Some(v));
        }
        for (i, a) in Variant::ALL.iter().enumerate() {
            for b in &Variant::ALL[i + 1..] {
                assert_ne!(a.capabilities(), b.capabilities(), "{a:?} and {b:?}");
            }
        }
    }

    /// Sizes that made the backend index out of bounds are refused with the field named.
    #[test]
    fn zero_sizes_and_bad_trpe_are_refused() {
        let ok = ModelConfig::tiny(Variant::Full);
        assert!(ok.validate().is_ok());
        let cases: [(ModelConfig, &str); 5] = [
            (
                ModelConfig {
                    d_model: 0,
                    ..ok.clone()
                },
                "d_model",
            ),
            (
                ModelConfig {
                    d_ff: 0,
                    ..ok.clone()
                },
                "d_ff",
            ),
            (
                ModelConfig {
                    trpe: TrpeConfig {
                        num_buckets: 0,
                        ..ok.trpe
                    },
                    ..ok.clone()
                },
                "trpe.num_buckets",
            ),
            (
                ModelConfig {
                    trpe: TrpeConfig {
                        theta: 1.0,
                        ..ok.trpe
                    },
                    ..ok.clone()
                },
                "trpe.theta",
            ),
            (
                ModelConfig {
                    trpe: TrpeConfig {
                        gamma: f64::NAN,
                        ..ok.trpe
                    },
                    ..ok.clone()
                },
                "trpe.gamma",
            ),
        ];
        for (cfg, field) in cases {
            let e = cfg.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }
}
