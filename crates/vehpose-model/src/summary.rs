//! Architecture summary (for `vehpose model --variant V`).

use burn::prelude::*;

use crate::config::{ModelConfig, Variant};
use crate::model::VehPoseModel;

/// Parameters of each top-level component, in forward order.
pub fn component_params(model: &VehPoseModel) -> Vec<(&'static str, usize)> {
    let mut v = vec![(
        "part_embedding (TBPM conv, 5 parts)",
        model.part_embedding.num_params(),
    )];
    if let Some(c) = &model.center_embedding {
        v.push(("center_embedding (vehicle centers)", c.num_params()));
    }
    v.push((
        "blocks (social body interaction)",
        model.blocks.num_params(),
    ));
    if let Some(e) = &model.vehicle_encoder {
        v.push(("vehicle_encoder (MLP)", e.num_params()));
    }
    if let Some(f) = &model.fusion {
        v.push(("fusion (PVI-CA / cross-attention)", f.num_params()));
    }
    v.push((
        "query_embedding (1-D conv)",
        model.query_embedding.num_params(),
    ));
    v.push(("decoder (Transformer decoder)", model.decoder.num_params()));
    v.push((
        "head (2 FC → DCT coefficients)",
        model.head1.num_params() + model.head2.num_params(),
    ));
    v
}

/// A human-readable summary of a configuration's network: shapes, components, parameters.
pub fn summary_for(cfg: &ModelConfig) -> String {
    let device = Device::flex();
    let model = cfg.init(&device);
    let mut s = String::new();
    let l = cfg.tokens_per_part();
    s.push_str(&format!("variant: {}\n", cfg.variant.name()));
    s.push_str(&format!(
        "input: pedestrians [B, P, {t}, 15, 3], vehicles [B, K, {t}, 8, 3]; output [B, P, {o}, 15, 3]\n",
        t = cfg.t_in,
        o = cfg.t_out
    ));
    s.push_str(&format!(
        "DCT: {} of {} input coefficients, {} of {} output; kernel {} → L = {} tokens per part\n",
        cfg.n_in(),
        cfg.t_disp(),
        cfg.n_out(),
        cfg.t_out,
        cfg.kernel,
        l
    ));
    s.push_str(&format!(
        "D = {}, heads = {}, FFN = {}, blocks = {}, decoder layers = {}, dropout = {}\n",
        cfg.d_model, cfg.heads, cfg.d_ff, cfg.encoder_blocks, cfg.decoder_layers, cfg.dropout
    ));
    let caps = cfg.variant.capabilities();
    let mut tokens = format!("tokens: P·5·{l} pedestrian");
    if !caps.sees_vehicles {
        tokens.push_str(" tokens; vehicles ignored");
    }
    if caps.vehicle_centers_as_parts {
        tokens.push_str(&format!(
            " + K·{l} vehicle-center tokens in the self-attention"
        ));
    }
    if caps.vehicle_branch {
        tokens.push_str(&format!(
            ", K·{}·{l} vehicle tokens ({:?} grouping), {}",
            cfg.grouping.count(),
            cfg.grouping,
            if caps.pvi_ca_trpe {
                "PVI-CA with extended TRPE"
            } else {
                "plain cross-attention"
            }
        ));
    }
    s.push_str(&tokens);
    s.push('\n');
    for (name, n) in component_params(&model) {
        s.push_str(&format!("  {name:<40} {n:>10}\n"));
    }
    s.push_str(&format!("parameters: {}\n", model.num_params()));
    s
}

/// Summary of a variant in the paper's configuration.
pub fn summary(variant: Variant) -> String {
    summary_for(&ModelConfig::paper(variant))
}
