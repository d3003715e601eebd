//! The enumerated command-line options as clap value enums, so that `--help` lists the
//! possible values and a wrong one is refused by clap with that list, and their conversions
//! into the libraries' types.

use clap::ValueEnum;
use vehpose_data::protocol::Protocol;
use vehpose_data::samples::Condition;
use vehpose_data::scene::Split;
use vehpose_model::run::Preset;
use vehpose_model::{Backend, Variant};

/// `--split`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitArg {
    Train,
    Validation,
    Test,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Split {
        match s {
            SplitArg::Train => Split::Train,
            SplitArg::Validation => Split::Validation,
            SplitArg::Test => Split::Test,
        }
    }
}

/// `--skeleton`: the joint layout of the poses written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SkeletonArg {
    /// SPEC §1: the MRT/TBIFormer order, with head top.
    Mrt,
    /// Waymo-3DSkelMo's 15 SMPL joints (spine3, no head; the paper's numbers).
    Skelmo,
}

impl From<SkeletonArg> for vehpose_data::Skeleton {
    fn from(s: SkeletonArg) -> Self {
        match s {
            SkeletonArg::Mrt => vehpose_data::Skeleton::Mrt,
            SkeletonArg::Skelmo => vehpose_data::Skeleton::Skelmo,
        }
    }
}

/// `--preset`: the network sizes a configuration starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// The paper's network (D 128, 8 heads, FFN 1024, 2 blocks).
    Paper,
    /// A small network that trains in minutes on a CPU (the demo's).
    Small,
    /// A very small network for tests.
    Tiny,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Preset {
        match p {
            PresetArg::Paper => Preset::Paper,
            PresetArg::Small => Preset::Small,
            PresetArg::Tiny => Preset::Tiny,
        }
    }
}

/// `--variant`: the networks of the paper's Table 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VariantArg {
    /// Pedestrians only; vehicles are ignored.
    Tbiformer,
    /// Each vehicle's center as an extra pseudo body part.
    VehicleCenter,
    /// The vehicle branch with plain cross-attention (no TRPE bias).
    NoTrpe,
    /// The paper's network: vehicle branch and PVI-CA with the extended TRPE.
    Full,
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Variant {
        match v {
            VariantArg::Tbiformer => Variant::Tbiformer,
            VariantArg::VehicleCenter => Variant::VehicleCenter,
            VariantArg::NoTrpe => Variant::NoTrpe,
            VariantArg::Full => Variant::Full,
        }
    }
}

/// `--protocol`: window lengths and frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    /// 25 fps, 50 observed → 25 forecast frames.
    Paper,
    /// 10 Hz, 20 observed → 10 forecast frames.
    #[value(name = "native10hz")]
    Native10Hz,
    /// Waymo-3DSkelMo's windows: 30 frames at 10 fps, stride 20, each cubic-interpolated
    /// to 50 observed + 25 forecast frames (≈ 25.5 fps; the paper's numbers).
    Skelmo,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Protocol {
        match p {
            ProtocolArg::Paper => Protocol::paper(),
            ProtocolArg::Native10Hz => Protocol::native10hz(),
            ProtocolArg::Skelmo => Protocol::skelmo(),
        }
    }
}

/// `--backend`: burn's compute backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// burn's pure-Rust CPU backend.
    Flex,
    /// LibTorch on the CPU (feature `tch`).
    Tch,
    /// wgpu's default adapter (feature `wgpu`).
    Wgpu,
    /// The first CUDA GPU (feature `cuda`).
    Cuda,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Backend {
        match b {
            BackendArg::Flex => Backend::Flex,
            BackendArg::Tch => Backend::Tch,
            BackendArg::Wgpu => Backend::Wgpu,
            BackendArg::Cuda => Backend::Cuda,
        }
    }
}

/// `--condition N_p,K` (clap value parser).
pub fn condition(s: &str) -> Result<Condition, String> {
    Condition::parse(s).ok_or_else(|| format!("takes N_p,K (e.g. 2,3), got {s:?}"))
}

/// A count of samples to show (`--first`, `--most-different`, `--riskiest`; clap value
/// parser): 0 would show nothing (the library shows at least one), so it is refused.
pub fn sample_count(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("0 samples would show nothing: give 1 or more".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{e} (a count of samples, 1 or more)")),
    }
}

/// A report tag (`eval --tag`; clap value parser): it goes into a file name, so letters,
/// digits, `-` and `_` only.
pub fn tag(s: &str) -> Result<String, String> {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        Ok(s.to_string())
    } else {
        Err(format!(
            "{s:?}: a tag is part of a file name: letters, digits, '-' and '_'"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_library_variant_has_an_option_of_its_name() {
        for v in VariantArg::value_variants() {
            let name = v.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(Variant::from(*v).name(), name);
        }
        assert_eq!(VariantArg::value_variants().len(), Variant::ALL.len());
        for s in SplitArg::value_variants() {
            let name = s.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(Split::from(*s).as_str(), name);
        }
        for b in BackendArg::value_variants() {
            let name = b.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(Backend::from(*b).name(), name);
        }
        assert_eq!(BackendArg::value_variants().len(), Backend::ALL.len());
        for p in ProtocolArg::value_variants() {
            let name = p.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(Protocol::from(*p).name, name);
        }
    }
}
