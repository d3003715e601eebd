//! Synthetic sets written through the native format: byte-identical for the same
//! parameters, readable back to exactly the generated scenes.

use std::collections::BTreeMap;
use std::path::Path;
use vehpose_data::format::{SceneSet, WriteOptions};
use vehpose_data::synth::{InteractionStats, SynthConfig, generate_scene, generate_set};

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn cfg() -> SynthConfig {
    SynthConfig {
        scenes: 5,
        duration_s: 3.0,
        pedestrians_per_scene: 10.0,
        ..SynthConfig::default()
    }
}

#[test]
fn same_parameters_give_byte_identical_sets_that_read_back_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let opts = WriteOptions {
        scenes_per_shard: 2,
        ..WriteOptions::default()
    };
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    let sa = generate_set(&cfg(), &a, opts.clone()).unwrap();
    let sb = generate_set(&cfg(), &b, opts.clone()).unwrap();
    assert_eq!(sa, sb);
    let (fa, fb) = (files(&a), files(&b));
    assert!(fa.len() > 3 * 3, "{:?}", fa.keys());
    assert_eq!(fa, fb, "two runs must write the same bytes");
    // Another seed: other bytes.
    generate_set(&SynthConfig { seed: 1, ..cfg() }, &c, opts).unwrap();
    assert_ne!(
        files(&c).get("pedestrians/part-00000.parquet"),
        fa.get("pedestrians/part-00000.parquet")
    );

    // Reading back gives exactly the generated scenes, in order, and the statistics add up.
    let set = SceneSet::open(&a).unwrap();
    assert_eq!(set.len(), 5);
    let mut total = InteractionStats::default();
    for i in 0..5 {
        let (scene, st) = generate_scene(&cfg(), i);
        assert_eq!(set.read_scene(i).unwrap(), scene, "scene {i}");
        total.merge(&st);
    }
    assert_eq!(total, sa);
    assert_eq!(
        set.manifest().counts.pedestrian_rows as usize,
        sa.pedestrian_rows
    );
    assert_eq!(set.manifest().counts.vehicle_rows as usize, sa.vehicle_rows);
}

#[test]
fn invalid_parameters_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("set");
    let err = generate_set(
        &SynthConfig { fps: 0.0, ..cfg() },
        &out,
        WriteOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("fps"), "{err}");
    assert!(!out.exists());
    let err = generate_set(
        &cfg(),
        &out,
        WriteOptions {
            scenes_per_shard: 0,
            ..WriteOptions::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("scenes_per_shard"), "{err}");
    assert!(!out.exists());
    // An existing set is not replaced without `overwrite`.
    let small = SynthConfig {
        scenes: 1,
        duration_s: 1.0,
        ..cfg()
    };
    generate_set(&small, &out, WriteOptions::default()).unwrap();
    assert!(generate_set(&small, &out, WriteOptions::default()).is_err());
    generate_set(
        &small,
        &out,
        WriteOptions {
            overwrite: true,
            ..WriteOptions::default()
        },
    )
    .unwrap();
}

/// `scenes` short 10 Hz scenes of a busy street: events and vehicle effects in each.
fn busy_street(scenes: usize) -> SynthConfig {
    SynthConfig {
        scenes,
        duration_s: 9.0,
        fps: 10.0,
        crosser_fraction: 0.7,
        vehicles_per_lane_per_s: 0.4,
        ..SynthConfig::default()
    }
}

/// The interaction events and vehicle effects of synthetic scenes survive the round trip
/// through the format exactly, and a set resampled to another rate keeps the events (times)
/// but not the effects (per frame of the old time base).
#[test]
fn events_and_vehicle_effects_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = busy_street(2);
    let dir = tmp.path().join("set");
    generate_set(&cfg, &dir, WriteOptions::default()).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let (mut events, mut entries) = (0, 0);
    for i in 0..2 {
        let read = set.read_scene(i).unwrap();
        assert_eq!(read, generate_scene(&cfg, i).0, "scene {i}");
        let fx = read.interactions.effects.as_ref().expect("computed");
        assert_eq!(fx.horizon, 10);
        events += read.interactions.events.len();
        entries += fx.entries.len();
        assert_eq!(set.manifest().scenes[i].effect_horizon, Some(10));
    }
    assert!(
        events > 0 && entries > 0,
        "{events} events, {entries} effects"
    );
    let summary = vehpose_data::inspect::summarize(&set).unwrap();
    assert_eq!(summary.events.values().sum::<usize>(), events);

    let slow = tmp.path().join("slow");
    let opts = vehpose_data::resample::ResampleOptions {
        fps: 5.0,
        max_gap_s: vehpose_data::resample::MAX_GAP_S,
    };
    vehpose_data::resample::resample_set(&set, &opts, &slow, WriteOptions::default()).unwrap();
    let slow = SceneSet::open(&slow).unwrap();
    let s = slow.read_scene(0).unwrap();
    assert!(s.interactions.effects.is_none());
    assert_eq!(
        s.interactions.events,
        set.read_scene(0).unwrap().interactions.events
    );
}

/// A manifest whose event count disagrees with the events table, or that promises vehicle
/// effects its shard has no file for, is an error naming the scene and both sides.
#[test]
fn an_edited_manifest_of_interactions_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = busy_street(1);
    let dir = tmp.path().join("set");
    generate_set(&cfg, &dir, WriteOptions::default()).unwrap();
    let mpath = dir.join("manifest.json");
    let original = std::fs::read_to_string(&mpath).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&original).unwrap();
    let events = m["scenes"][0]["events"].as_u64().expect("events counted");
    m["scenes"][0]["events"] = serde_json::json!(events + 1);
    std::fs::write(&mpath, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    let err = SceneSet::open(&dir)
        .unwrap()
        .read_scene(0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("synth-000000")
            && err.contains(&format!("{} interaction events", events + 1))
            && err.contains(&format!("holds {events}")),
        "{err}"
    );
    let mut m: serde_json::Value = serde_json::from_str(&original).unwrap();
    m["shards"][0]
        .as_object_mut()
        .unwrap()
        .remove("vehicle_effects");
    std::fs::write(&mpath, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    let err = SceneSet::open_with(
        &dir,
        &vehpose_data::format::OpenOptions { verify_hash: false },
    )
    .unwrap()
    .read_scene(0)
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("vehicle effects") && err.contains("shard 0"),
        "{err}"
    );
}
