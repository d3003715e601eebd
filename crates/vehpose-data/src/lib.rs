//! vehpose-data: everything about scenes that does not need a deep-learning framework —
//! the scene model (SPEC §1), geometry, the native Parquet scene format, temporal
//! resampling (SPEC §3) and synthetic pedestrian–vehicle interaction scenes.

pub mod error;
pub mod geometry;
pub mod parallel;
pub mod scene;
pub mod skeleton;
pub mod staging;

pub use error::{Error, Result};
pub use geometry::{BOX_EDGES, CornerGrouping, VehicleBox};
pub use scene::{BoxTrack, PedestrianTrack, Scene, Split, VehicleTrack};
pub use skeleton::{BONES, BodyPart, JOINT_NAMES, Joint, NUM_JOINTS, Pose, Skeleton};
pub mod export;
pub mod forecast;
pub mod format;
pub mod import;
pub mod inspect;
pub mod interactions;
pub mod lift;
pub mod metrics;
pub mod motion_stats;
pub mod protocol;
pub mod real_set;
pub mod report;
pub mod resample;
pub mod risk;
pub mod samples;
pub mod segment;
pub mod subsets;
pub mod synth;
