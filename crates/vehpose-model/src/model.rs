//! The networks (paper §3), written once for every burn backend (`Tensor<D>` on a run-time
//! `Device`). Shapes are noted as `[B, N, D]` etc.; `N = P·5·L` pedestrian tokens,
//! `U = K·B_V·L` vehicle tokens.

use burn::module::Param;
use burn::nn::{
    Dropout, DropoutConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig,
};
use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::{relu, softmax};
use vehpose_data::skeleton::NUM_JOINTS;

use crate::batch::{Batch, RelIndex};
use crate::config::ModelConfig;
use crate::dct::dct_matrix;
use crate::error::ConfigError;
use crate::inputs::VEHICLE_CONTEXT_FEATURES;

const J3: usize = NUM_JOINTS * 3;

// ---------------------------------------------------------------------------------------------
// Attention with the contextual TRPE bias.

/// Configuration of [`Attention`].
#[derive(Debug, Clone)]
pub struct AttentionConfig {
    /// Model width D.
    pub d_model: usize,
    /// Heads H.
    pub heads: usize,
    /// TRPE buckets (`None`: plain attention).
    pub rel_buckets: Option<usize>,
}

/// Multi-head attention `softmax((QKᵀ + B)/√d_h) V` with the contextual relative bias
/// `B_ij = q_i · E_h[bucket_ij]` (E a learned `[H, buckets, d_h]` table).
#[derive(Module, Debug)]
pub struct Attention {
    /// Q projection.
    pub query: Linear,
    /// K projection.
    pub key: Linear,
    /// V projection.
    pub value: Linear,
    /// Output projection.
    pub output: Linear,
    /// TRPE embedding table `[H, buckets, d_h]`.
    pub rel: Option<Param<Tensor<3>>>,
    heads: usize,
}

impl AttentionConfig {
    /// Builds the module.
    pub fn init(&self, device: &Device) -> Attention {
        let d = self.d_model;
        let dh = d / self.heads;
        Attention {
            query: LinearConfig::new(d, d).init(device),
            key: LinearConfig::new(d, d).init(device),
            value: LinearConfig::new(d, d).init(device),
            output: LinearConfig::new(d, d).init(device),
            rel: self.rel_buckets.map(|nb| {
                Initializer::Normal {
                    mean: 0.0,
                    std: (1.0 / dh as f64).sqrt(),
                }
                .init([self.heads, nb, dh], device)
            }),
            heads: self.heads,
        }
    }
}

/// Adds a per-(query, key agent) bias `[B, H, N, G]` to logits `[B, H, N, M]` whose keys are
/// laid out as consecutive segments of `(agents, tokens per agent)`.
pub fn add_grouped_bias(
    logits: Tensor<4>,
    bias: Tensor<4>,
    segments: &[(usize, usize)],
) -> Tensor<4> {
    let [b, h, n, m] = logits.dims();
    let add = |lg: Tensor<4>, bs: Tensor<4>, agents: usize, size: usize| -> Tensor<4> {
        let lg5: Tensor<5> = lg.reshape([b, h, n, agents, size]); // [B,H,N,G_s,S]
        let bs5: Tensor<5> = bs.unsqueeze_dim(4); //                    [B,H,N,G_s,1]
        (lg5 + bs5).reshape([b, h, n, agents * size])
    };
    if segments.len() == 1 {
        let (a, s) = segments[0];
        debug_assert_eq!(a * s, m);
        return add(logits, bias, a, s);
    }
    let mut parts = Vec::with_capacity(segments.len());
    let (mut off, mut goff) = (0, 0);
    for &(a, s) in segments {
        let lg = logits.clone().narrow(3, off, a * s);
        let bs = bias.clone().narrow(3, goff, a);
        parts.push(add(lg, bs, a, s));
        off += a * s;
        goff += a;
    }
    Tensor::cat(parts, 3)
}

impl Attention {
    fn heads_split(&self, x: Tensor<3>) -> Tensor<4> {
        let [b, n, d] = x.dims();
        x.reshape([b, n, self.heads, d / self.heads])
            .swap_dims(1, 2) // [B,H,N,dh]
    }

    /// `xq [B, N, D]`, `xkv [B, M, D]`, optional TRPE indices → `[B, N, D]`.
    pub fn forward(&self, xq: Tensor<3>, xkv: Tensor<3>, rel: Option<&RelIndex>) -> Tensor<3> {
        let [b, n, d] = xq.dims();
        let dh = d / self.heads;
        // softmax((QKᵀ + B)/√d_h) with B = q·E: scaling q once by 1/√d_h scales both terms
        // (one pass over [B,H,N,dh] instead of one over the [B,H,N,M] logits).
        let q = self
            .heads_split(self.query.forward(xq))
            .mul_scalar(1.0 / (dh as f64).sqrt()); // [B,H,N,dh]
        let k = self.heads_split(self.key.forward(xkv.clone())); //  [B,H,M,dh]
        let v = self.heads_split(self.value.forward(xkv)); //        [B,H,M,dh]
        let mut logits = q.clone().matmul(k.swap_dims(2, 3)); //     [B,H,N,M]
        if let (Some(table), Some(rel)) = (&self.rel, rel) {
            let e: Tensor<4> = table.val().swap_dims(1, 2).unsqueeze_dim(0); // [1,H,dh,nb]
            let qe = q.matmul(e); //                                             [B,H,N,nb]
            let bias = qe.gather(3, rel.index.clone()); //                       [B,H,N,G]
            logits = add_grouped_bias(logits, bias, &rel.segments); //          [B,H,N,M]
        }
        let attn = softmax(logits, 3); //                                       [B,H,N,M]
        let out = attn.matmul(v); //                                            [B,H,N,dh]
        self.output.forward(out.swap_dims(1, 2).reshape([b, n, d])) //          [B,N,D]
    }
}

// ---------------------------------------------------------------------------------------------
// Blocks.

/// Configuration of the position-wise feed-forward + post-LayerNorm sub-layers.
#[derive(Debug, Clone)]
pub struct BlockConfig {
    /// D.
    pub d_model: usize,
    /// Heads.
    pub heads: usize,
    /// Feed-forward width.
    pub d_ff: usize,
    /// Dropout.
    pub dropout: f64,
    /// TRPE buckets of the attention (None: plain).
    pub rel_buckets: Option<usize>,
}

/// Social Body Interaction block: `x ← LN(x + Drop(MHSA_TRPE(x)))`,
/// `x ← LN(x + Drop(W₂ ReLU(W₁ x)))`.
#[derive(Module, Debug)]
pub struct SbiBlock {
    /// Self-attention with the TRPE bias.
    pub attention: Attention,
    /// Post-attention LayerNorm.
    pub norm1: LayerNorm,
    /// FFN in.
    pub ff1: Linear,
    /// FFN out.
    pub ff2: Linear,
    /// Post-FFN LayerNorm.
    pub norm2: LayerNorm,
    /// Residual dropout.
    pub dropout: Dropout,
}

impl BlockConfig {
    /// Builds an SBI block.
    pub fn init_sbi(&self, device: &Device) -> SbiBlock {
        SbiBlock {
            attention: AttentionConfig {
                d_model: self.d_model,
                heads: self.heads,
                rel_buckets: self.rel_buckets,
            }
            .init(device),
            norm1: LayerNormConfig::new(self.d_model).init(device),
            ff1: LinearConfig::new(self.d_model, self.d_ff).init(device),
            ff2: LinearConfig::new(self.d_ff, self.d_model).init(device),
            norm2: LayerNormConfig::new(self.d_model).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }

    /// Builds a decoder layer (self-attention, cross-attention, FFN; no TRPE).
    pub fn init_decoder(&self, device: &Device) -> DecoderLayer {
        let plain = AttentionConfig {
            d_model: self.d_model,
            heads: self.heads,
            rel_buckets: None,
        };
        DecoderLayer {
            self_attention: plain.init(device),
            norm1: LayerNormConfig::new(self.d_model).init(device),
            cross_attention: plain.init(device),
            norm2: LayerNormConfig::new(self.d_model).init(device),
            ff1: LinearConfig::new(self.d_model, self.d_ff).init(device),
            ff2: LinearConfig::new(self.d_ff, self.d_model).init(device),
            norm3: LayerNormConfig::new(self.d_model).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }

    /// Builds the PVI-CA fusion (TRPE bias when `rel_buckets` is set).
    pub fn init_fusion(&self, device: &Device) -> CrossFusion {
        CrossFusion {
            attention: AttentionConfig {
                d_model: self.d_model,
                heads: self.heads,
                rel_buckets: self.rel_buckets,
            }
            .init(device),
            norm: LayerNormConfig::new(self.d_model).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

impl SbiBlock {
    /// `[B, N, D]` → `[B, N, D]`.
    pub fn forward(&self, x: Tensor<3>, rel: &RelIndex) -> Tensor<3> {
        let a = self.attention.forward(x.clone(), x.clone(), Some(rel)); //  [B,N,D]
        let x = self.norm1.forward(x + self.dropout.forward(a)); //          [B,N,D]
        let f = self.ff2.forward(relu(self.ff1.forward(x.clone()))); //      [B,N,D]
        self.norm2.forward(x + self.dropout.forward(f)) //                   [B,N,D]
    }
}

/// PVI-CA: `H ← LN(H^p + Drop(CA(H^p, H^v, B_TRPE)))`.
#[derive(Module, Debug)]
pub struct CrossFusion {
    /// Cross-attention (queries: pedestrian tokens; keys/values: vehicle tokens).
    pub attention: Attention,
    /// Post LayerNorm.
    pub norm: LayerNorm,
    /// Residual dropout.
    pub dropout: Dropout,
}

impl CrossFusion {
    /// `hp [B, N, D]`, `hv [B, U, D]` → `[B, N, D]`.
    pub fn forward(&self, hp: Tensor<3>, hv: Tensor<3>, rel: Option<&RelIndex>) -> Tensor<3> {
        let a = self.attention.forward(hp.clone(), hv, rel); // [B,N,D]
        self.norm.forward(hp + self.dropout.forward(a))
    }
}

/// A standard post-norm Transformer decoder layer.
#[derive(Module, Debug)]
pub struct DecoderLayer {
    /// Self-attention over the P queries.
    pub self_attention: Attention,
    /// LN 1.
    pub norm1: LayerNorm,
    /// Cross-attention to the fused features.
    pub cross_attention: Attention,
    /// LN 2.
    pub norm2: LayerNorm,
    /// FFN in.
    pub ff1: Linear,
    /// FFN out.
    pub ff2: Linear,
    /// LN 3.
    pub norm3: LayerNorm,
    /// Residual dropout.
    pub dropout: Dropout,
}

impl DecoderLayer {
    /// `q [B, P, D]`, `memory [B, M, D]` → `[B, P, D]`.
    pub fn forward(&self, q: Tensor<3>, memory: Tensor<3>) -> Tensor<3> {
        let a = self.self_attention.forward(q.clone(), q.clone(), None);
        let q = self.norm1.forward(q + self.dropout.forward(a));
        let c = self.cross_attention.forward(q.clone(), memory, None);
        let q = self.norm2.forward(q + self.dropout.forward(c));
        let f = self.ff2.forward(relu(self.ff1.forward(q.clone())));
        self.norm3.forward(q + self.dropout.forward(f))
    }
}

/// Per-body-part convolutional embedding of the TBPM windows: for part `a`,
/// `token = W_a · window + b_a`, `W_a` `[9·kernel, D]` — a `Conv1d(9, D, kernel)` per part,
/// evaluated on the pre-cut windows as one batched matrix product.
#[derive(Module, Debug)]
pub struct PartEmbedding {
    /// `[5, 9·kernel, D]`.
    pub weight: Param<Tensor<3>>,
    /// `[5, D]`.
    pub bias: Param<Tensor<2>>,
}

impl PartEmbedding {
    fn new(parts: usize, fan_in: usize, d: usize, device: &Device) -> Self {
        let bound = 1.0 / (fan_in as f64).sqrt();
        let init = Initializer::Uniform {
            min: -bound,
            max: bound,
        };
        Self {
            weight: init.init([parts, fan_in, d], device),
            bias: init.init([parts, d], device),
        }
    }

    /// `[B·P, 5, L, 9k]` → `[B·P, 5, L, D]`.
    pub fn forward(&self, windows: Tensor<4>) -> Tensor<4> {
        let [parts, _, d] = self.weight.dims();
        let w: Tensor<4> = self.weight.val().unsqueeze_dim(0); //  [1,5,9k,D]
        let b: Tensor<4> = self.bias.val().reshape([1, parts, 1, d]); // [1,5,1,D]
        windows.matmul(w) + b
    }
}

/// Vehicle encoder MLP: `W₂ ReLU(W₁ window + TPE + IE)`.
#[derive(Module, Debug)]
pub struct VehicleEncoder {
    /// `F → D` (`F` = [`ModelConfig::vehicle_features`]).
    pub fc1: Linear,
    /// `D → D`.
    pub fc2: Linear,
}

impl VehicleEncoder {
    /// `windows [B, U, F]`, `encoding [B, U, D]` → `[B, U, D]`.
    pub fn forward(&self, windows: Tensor<3>, encoding: Tensor<3>) -> Tensor<3> {
        self.fc2.forward(relu(self.fc1.forward(windows) + encoding))
    }
}

/// The vehicle context encoder (`model.vehicle_context`): an MLP over each (pedestrian,
/// vehicle) pair's context features, max-pooled over the vehicles, added to that
/// pedestrian's decoder query.
#[derive(Module, Debug)]
pub struct VehicleContextEncoder {
    /// `15 → D`.
    pub fc1: Linear,
    /// `D → D`.
    pub fc2: Linear,
}

impl VehicleContextEncoder {
    /// `context [B, P, K, 15]` → `[B, P, D]`.
    pub fn forward(&self, context: Tensor<4>) -> Tensor<3> {
        let h = self.fc2.forward(relu(self.fc1.forward(context))); //              [B,P,K,D]
        h.max_dim(2).squeeze_dim(2) //                                             [B,P,D]
    }
}

// ---------------------------------------------------------------------------------------------
// The network.

/// The forecasting network (any [`Variant`](crate::config::Variant)).
#[derive(Module, Debug)]
pub struct VehPoseModel {
    /// TBPM embedding.
    pub part_embedding: PartEmbedding,
    /// Vehicle-center pseudo-part embedding (`vehicle-center`).
    pub center_embedding: Option<Linear>,
    /// TBIFormer (SBI) blocks.
    pub blocks: Vec<SbiBlock>,
    /// Vehicle encoder (vehicle branch).
    pub vehicle_encoder: Option<VehicleEncoder>,
    /// PVI-CA / plain cross-attention fusion (vehicle branch).
    pub fusion: Option<CrossFusion>,
    /// Vehicle context encoder (`vehicle_context`, variants that see vehicles).
    pub vehicle_context: Option<VehicleContextEncoder>,
    /// Decoder query embedding (the 1-D convolution over the last sub-sequence).
    pub query_embedding: Linear,
    /// Decoder layers.
    pub decoder: Vec<DecoderLayer>,
    /// First output FC.
    pub head1: Linear,
    /// Second output FC → `n_out · 45` DCT coefficients.
    pub head2: Linear,
    /// `[n_out, 2·T_out]`: IDCT (first half) and cumulative-sum∘IDCT (second half).
    pub synthesis: Tensor<2>,
    #[module(skip)]
    config: ModelConfig,
}

/// Network outputs.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// `[B, P, T_out, 45]` predicted future displacements.
    pub displacements: Tensor<4>,
    /// `[B, P, T_out, 45]` predicted future positions (last observed pose + cumulative sum).
    pub positions: Tensor<4>,
}

impl Prediction {
    /// Positions as `[B, P, T_out, 15, 3]`.
    pub fn poses(&self) -> Tensor<5> {
        let [b, p, t, _] = self.positions.dims();
        self.positions.clone().reshape([b, p, t, NUM_JOINTS, 3])
    }
}

impl ModelConfig {
    /// Builds the network for this configuration, or says which field is invalid.
    pub fn try_init(&self, device: &Device) -> Result<VehPoseModel, ConfigError> {
        self.validate()?;
        Ok(self.init(device))
    }

    /// Builds the network for this configuration (burn's convention, for configurations
    /// made in code).
    ///
    /// # Panics
    /// If the configuration is invalid ([`ModelConfig::validate`]); configurations read
    /// from files go through [`ModelConfig::try_init`].
    pub fn init(&self, device: &Device) -> VehPoseModel {
        if let Err(e) = self.validate() {
            panic!("invalid model configuration: {e}");
        }
        let (d, k) = (self.d_model, self.kernel);
        let nb = self.trpe.num_buckets;
        let blk = BlockConfig {
            d_model: d,
            heads: self.heads,
            d_ff: self.d_ff,
            dropout: self.dropout,
            rel_buckets: Some(nb),
        };
        let caps = self.variant.capabilities();
        let branch = caps.vehicle_branch;
        let fusion_rel = caps.pvi_ca_trpe.then_some(nb);
        // Synthesis matrix: coefficients → displacements (IDCT) and → position offsets.
        let m = dct_matrix(self.t_out, self.n_out());
        let (t, n) = (self.t_out, self.n_out());
        let mut syn = vec![0f32; n * 2 * t];
        for c in 0..n {
            let mut acc = 0.0;
            for tt in 0..t {
                let v = m.at(c, tt);
                acc += v;
                syn[c * 2 * t + tt] = v as f32;
                syn[c * 2 * t + t + tt] = acc as f32;
            }
        }
        VehPoseModel {
            part_embedding: PartEmbedding::new(self.parts(), 9 * k, d, device),
            center_embedding: caps
                .vehicle_centers_as_parts
                .then(|| LinearConfig::new(self.vehicle_features(), d).init(device)),
            blocks: (0..self.encoder_blocks)
                .map(|_| blk.init_sbi(device))
                .collect(),
            vehicle_encoder: branch.then(|| VehicleEncoder {
                fc1: LinearConfig::new(self.vehicle_features(), d).init(device),
                fc2: LinearConfig::new(d, d).init(device),
            }),
            fusion: branch.then(|| {
                BlockConfig {
                    rel_buckets: fusion_rel,
                    ..blk.clone()
                }
                .init_fusion(device)
            }),
            vehicle_context: (self.vehicle_context && caps.sees_vehicles).then(|| {
                VehicleContextEncoder {
                    fc1: LinearConfig::new(VEHICLE_CONTEXT_FEATURES, d).init(device),
                    fc2: LinearConfig::new(d, d).init(device),
                }
            }),
            query_embedding: LinearConfig::new(J3 * k, d).init(device),
            decoder: (0..self.decoder_layers)
                .map(|_| blk.init_decoder(device))
                .collect(),
            head1: LinearConfig::new(d, d).init(device),
            head2: LinearConfig::new(d, n * J3).init(device),
            synthesis: Tensor::from_data(TensorData::new(syn, [n, 2 * t]), device),
            config: self.clone(),
        }
    }
}

impl VehPoseModel {
    /// The configuration the network was built from.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Forward pass on a prepared batch.
    pub fn forward(&self, batch: &Batch) -> Prediction {
        let cfg = &self.config;
        let (b, p) = (batch.batch, batch.persons);
        let (l, d) = (cfg.tokens_per_part(), cfg.d_model);
        let n = p * cfg.parts() * l;
        // Pedestrian tokens, order (person, part, window).
        let tokens = self.part_embedding.forward(batch.part_windows.clone()); // [B·P,5,L,D]
        let mut h = tokens.reshape([b, n, d]) + batch.ped_encoding.clone(); //     [B,N,D]
        if let (Some(emb), Some(w), Some(e)) = (
            &self.center_embedding,
            &batch.center_windows,
            &batch.center_encoding,
        ) {
            let c = emb.forward(w.clone()) + e.clone(); //                         [B,K·L,D]
            h = Tensor::cat(vec![h, c], 1); //                                     [B,N+K·L,D]
        }
        for blk in &self.blocks {
            h = blk.forward(h, &batch.self_rel); //                                [B,N(+K·L),D]
        }
        let memory = match (
            &self.vehicle_encoder,
            &self.fusion,
            &batch.vehicle_windows,
            &batch.vehicle_encoding,
        ) {
            (Some(enc), Some(fuse), Some(w), Some(e)) => {
                let hv = enc.forward(w.clone(), e.clone()); //                     [B,U,D]
                let fused = fuse.forward(h, hv.clone(), batch.cross_rel.as_ref()); // [B,N,D]
                if cfg.decoder_reads_vehicles {
                    Tensor::cat(vec![fused, hv], 1) //                              [B,N+U,D]
                } else {
                    fused
                }
            }
            _ => h,
        };
        // Decoder: one query per pedestrian.
        let mut q =
            self.query_embedding.forward(batch.query_input.clone()) + batch.query_encoding.clone(); // [B,P,D]
        if let (Some(enc), Some(ctx)) = (&self.vehicle_context, &batch.vehicle_context) {
            q = q + enc.forward(ctx.clone()); //                                    [B,P,D]
        }
        for layer in &self.decoder {
            q = layer.forward(q, memory.clone()); //                               [B,P,D]
        }
        let coef = self.head2.forward(relu(self.head1.forward(q))); //             [B,P,n·45]
        let (nc, t) = (cfg.n_out(), cfg.t_out);
        let coef = coef.reshape([b * p, nc, J3]).swap_dims(1, 2); //               [B·P,45,n]
        let syn: Tensor<3> = self.synthesis.clone().unsqueeze_dim(0); //           [1,n,2T]
        let mut out = coef.matmul(syn).swap_dims(1, 2); //                         [B·P,2T,45]
        if let Some(rot) = &batch.frame_rotation {
            // Facing frame → sample frame, per sample.
            let rows: Tensor<3> = out.reshape([b, p * 2 * t * NUM_JOINTS, 3]); //     [B,P·2T·15,3]
            out = rows.matmul(rot.clone()).reshape([b * p, 2 * t, J3]); //            [B·P,2T,45]
        }
        let mut disp = out.clone().narrow(1, 0, t).reshape([b, p, t, J3]); //      [B,P,T,45]
        let mut offs = out.narrow(1, t, t).reshape([b, p, t, J3]); //              [B,P,T,45]
        if let Some(v) = &batch.velocity_prior {
            // The constant-velocity rollout: v per frame, v·(τ + 1) after τ + 1 frames.
            let v: Tensor<4> = v.clone().unsqueeze_dim(2); //                         [B,P,1,45]
            let ramp: Vec<f32> = (1..=t).map(|k| k as f32).collect();
            let steps = Tensor::<4>::from_data(TensorData::new(ramp, [1, 1, t, 1]), &v.device()); // [1,1,T,1]
            disp = disp + v.clone(); //                                                 [B,P,T,45]
            offs = offs + v * steps; //                                                 [B,P,T,45]
        }
        let last: Tensor<4> = batch.last_pose.clone().unsqueeze_dim(2); //         [B,P,1,45]
        Prediction {
            displacements: disp,
            positions: offs + last,
        }
    }
}

/// MPJPE: mean over samples, persons, frames and joints of `‖ŷ − y‖₂` (`[B, P, T, 45]`
/// inputs). On the displacements it is the paper's training objective; `train.loss =
/// "positions"` applies it to the positions.
pub fn mpjpe_displacement_loss(pred: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
    let [b, p, t, _] = pred.dims();
    let diff: Tensor<5> = (pred - target).reshape([b, p, t, NUM_JOINTS, 3]);
    diff.square().sum_dim(4).add_scalar(1e-12).sqrt().mean()
}

/// Mean over samples, persons, frames and joints of `‖ŷ − y‖₂²` (`[B, P, T, 45]` inputs,
/// m²): `train.loss = "positions-squared"`.
pub fn mean_squared_joint_distance(pred: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
    let [b, p, t, _] = pred.dims();
    let diff: Tensor<5> = (pred - target).reshape([b, p, t, NUM_JOINTS, 3]);
    diff.square().sum_dim(4).mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trpe::{expand_full, query_agent_buckets};
    use burn::tensor::{Distribution, Tolerance};

    /// The broadcast TRPE bias equals the explicit token × token gather, element by element.
    #[test]
    fn grouped_bias_equals_explicit_token_expansion() {
        let device = Device::flex();
        let (b, h, d, l_n, nb) = (2usize, 2usize, 8usize, 3usize, 10usize);
        // Query agents: 2 pedestrians (5 parts) + 1 vehicle center (1 part); same as keys.
        let parts = [5usize, 5, 1];
        let a_n = parts.len();
        let n: usize = parts.iter().sum::<usize>() * l_n;
        let att = AttentionConfig {
            d_model: d,
            heads: h,
            rel_buckets: Some(nb),
        }
        .init(&device);
        let x = Tensor::<3>::random([b, n, d], Distribution::Normal(0.0, 1.0), &device);
        let mut rows_all = Vec::new();
        let mut full_all = Vec::new();
        for s in 0..b {
            let agent: Vec<u8> = (0..a_n * a_n * l_n)
                .map(|i| ((i * 7 + s * 3) % nb) as u8)
                .collect();
            let rows = query_agent_buckets(&agent, &parts, a_n, l_n);
            let full = expand_full(&rows, &parts, l_n);
            for _ in 0..h {
                rows_all.extend(rows.iter().map(|&v| v as i64));
                full_all.extend(full.iter().map(|&v| v as i64));
            }
        }
        let rel = RelIndex {
            index: Tensor::from_data(TensorData::new(rows_all, [b, h, n, a_n]), &device),
            segments: vec![(2, 5 * l_n), (1, l_n)],
        };
        let got = att.forward(x.clone(), x.clone(), Some(&rel));
        // Reference: explicit [B, H, N, N] gather of q·E.
        let q = att.heads_split(att.query.forward(x.clone()));
        let k = att.heads_split(att.key.forward(x.clone()));
        let v = att.heads_split(att.value.forward(x));
        let e: Tensor<4> = att
            .rel
            .as_ref()
            .unwrap()
            .val()
            .swap_dims(1, 2)
            .unsqueeze_dim(0);
        let qe = q.clone().matmul(e); // [B,H,N,nb]
        let full_idx =
            Tensor::<4, Int>::from_data(TensorData::new(full_all, [b, h, n, n]), &device);
        // bias_full[b,h,i,j] = qe[b,h,i,full_idx[b,h,i,j]]
        let bias_full = qe.gather(3, full_idx);
        let logits =
            (q.matmul(k.swap_dims(2, 3)) + bias_full).mul_scalar(1.0 / ((d / h) as f64).sqrt());
        let out = softmax(logits, 3)
            .matmul(v)
            .swap_dims(1, 2)
            .reshape([b, n, d]);
        let want = att.output.forward(out);
        got.to_data()
            .assert_approx_eq::<f32>(&want.to_data(), Tolerance::absolute(1e-5));
    }
}
