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
