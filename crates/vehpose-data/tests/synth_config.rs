//! Validation of the synthetic-scene parameters and the statistics type.

use vehpose_data::Error;
use vehpose_data::synth::{InteractionStats, SynthConfig};

fn invalid(cfg: SynthConfig, needle: &str) {
    match cfg.validate() {
        Err(Error::Invalid(msg)) => assert!(
            msg.contains(needle),
            "message {msg:?} should name {needle:?}"
        ),
        other => panic!("expected Error::Invalid naming {needle:?}, got {other:?}"),
    }
}

#[test]
fn default_is_valid_and_dataset_like() {
    let c = SynthConfig::default();
    c.validate().unwrap();
    assert_eq!(c.scenes, 8);
    assert_eq!(c.fps, 25.0);
    assert_eq!(c.duration_s, 17.0);
    assert_eq!(c.pedestrians_per_scene, 27.0);
    assert!(c.noise_m > 0.0 && c.noise_m < 0.02);
    SynthConfig {
        scenes: 837,
        fps: 10.0,
        noise_m: 0.0,
        dropout_prob: 0.0,
        ..c
    }
    .validate()
    .unwrap();
}

#[test]
fn bad_parameters_are_named() {
    let d = SynthConfig::default;
    invalid(SynthConfig { fps: 0.0, ..d() }, "fps");
    invalid(SynthConfig { fps: -25.0, ..d() }, "fps");
    invalid(
        SynthConfig {
            fps: f64::NAN,
            ..d()
        },
        "fps",
    );
    invalid(
        SynthConfig {
            duration_s: 0.0,
            ..d()
        },
        "duration_s",
    );
    invalid(
        SynthConfig {
            duration_s: -1.0,
            ..d()
        },
        "duration_s",
    );
    invalid(
        SynthConfig {
            duration_s: f64::INFINITY,
            ..d()
        },
        "duration_s",
    );
    invalid(SynthConfig { scenes: 0, ..d() }, "scenes");
    invalid(
        SynthConfig {
            pedestrians_per_scene: -1.0,
            ..d()
        },
        "pedestrians_per_scene",
    );
    invalid(
        SynthConfig {
            noise_m: -0.001,
            ..d()
        },
        "noise_m",
    );
    for dropout_prob in [-0.1, 2.0] {
        invalid(
            SynthConfig {
                dropout_prob,
                ..d()
            },
            "dropout_prob",
        );
    }
    invalid(
        SynthConfig {
            courteous_prob: 1.5,
            ..d()
        },
        "courteous_prob",
    );
    invalid(
        SynthConfig {
            jaywalk_prob: -0.5,
            ..d()
        },
        "jaywalk_prob",
    );
    invalid(
        SynthConfig {
            crosser_fraction: 0.95,
            ..d()
        },
        "crosser_fraction",
    );
    invalid(
        SynthConfig {
            vehicles_per_lane_per_s: 5.0,
            ..d()
        },
        "vehicles_per_lane_per_s",
    );
    invalid(SynthConfig { fps: 1e5, ..d() }, "fps");
}

#[test]
fn config_round_trips_and_fills_defaults() {
    let c = SynthConfig {
        scenes: 3,
        seed: 42,
        fps: 10.0,
        ..SynthConfig::default()
    };
    let json = serde_json::to_string(&c).unwrap();
    let back: SynthConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back.seed, 42);
    assert_eq!(back.fps, 10.0);
    let partial: SynthConfig = serde_json::from_str(r#"{"scenes": 5, "seed": 7}"#).unwrap();
    assert_eq!(partial.scenes, 5);
    assert_eq!(partial.duration_s, 17.0);
}

#[test]
fn stats_merge_and_display() {
    let a = InteractionStats {
        scenes: 1,
        pedestrians: 10,
        waited_for_vehicle: 2,
        vehicle_triggered: 3,
        ..Default::default()
    };
    let mut t = InteractionStats::default();
    t.merge(&a);
    t.merge(&a);
    assert_eq!(t.scenes, 2);
    assert_eq!(t.pedestrians, 20);
    assert_eq!(t.waited_for_vehicle, 4);
    let text = t.to_string();
    assert!(text.contains("20 pedestrians"), "{text}");
    assert!(text.contains("waited at the curb"), "{text}");
    assert!(text.contains("20.0 %"), "{text}");
}
