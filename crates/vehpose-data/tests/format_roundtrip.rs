//! The native scene format round-trips exactly, writes deterministic bytes, reads scenes
//! alone, and never leaves partial output.

use std::path::Path;
use vehpose_data::format::{
    MANIFEST_FILE, OpenOptions, SceneSet, SceneSetWriter, WriteOptions, write_scenes,
};
use vehpose_data::inspect::summarize;
use vehpose_data::{
    BoxTrack, Error, PedestrianTrack, Pose, Scene, Split, VehicleBox, VehicleTrack,
};

fn pose(seed: f64) -> Pose {
    let mut p = [[0.0; 3]; 15];
    for (j, joint) in p.iter_mut().enumerate() {
        for (a, v) in joint.iter_mut().enumerate() {
            *v = seed + j as f64 * 0.1 + a as f64 * 0.01;
        }
    }
    p
}

fn vbox(x: f64) -> VehicleBox {
    VehicleBox {
        center: [x, -2.5, 0.8],
        length: 4.5,
        width: 1.9,
        height: 1.6,
        heading: 0.3,
    }
}

/// A scene with absent frames, an empty time-base frame (frame 2: nobody present) and
/// awkward f64 values.
fn scene(id: &str, split: Option<Split>) -> Scene {
    let t: Vec<i64> = (0..6).map(|f| 1_000_000 + f * 100_000).collect();
    let mut special = pose(0.0);
    special[0] = [0.1 + 0.2, -0.0, 1e-300];
    special[1] = [f64::MIN_POSITIVE, f64::MAX, -f64::EPSILON];
    special[2] = [5e-324, -1e308, std::f64::consts::PI];
    Scene {
        id: id.into(),
        source: "test".into(),
        split,
        timestamps_us: t,
        pedestrians: vec![
            PedestrianTrack {
                id: "p2".into(),
                poses: vec![
                    Some(special),
                    Some(pose(1.0)),
                    None,
                    None,
                    Some(pose(2.0)),
                    None,
                ],
            },
            PedestrianTrack {
                id: "p1".into(),
                poses: vec![
                    None,
                    Some(pose(3.0)),
                    None,
                    Some(pose(4.0)),
                    Some(pose(5.0)),
                    Some(pose(6.0)),
                ],
            },
        ],
        vehicles: vec![
            VehicleTrack {
                id: "v9".into(),
                category: Some("BUS".into()),
                boxes: vec![
                    Some(vbox(0.1 + 0.2)),
                    None,
                    None,
                    Some(vbox(-0.0)),
                    None,
                    None,
                ],
            },
            VehicleTrack {
                id: "v1".into(),
                category: None,
                boxes: vec![None, Some(vbox(1e-300)), None, None, None, Some(vbox(3.0))],
            },
        ],
        // Box-only tracks in the validation scene only, so both shards with and without
        // the optional table are round-tripped.
        box_tracks: if split == Some(Split::Validation) {
            vec![
                BoxTrack {
                    id: "b7".into(),
                    category: Some("pedestrian".into()),
                    boxes: vec![None, Some(vbox(0.5)), Some(vbox(0.6)), None, None, None],
                },
                BoxTrack {
                    id: "b2".into(),
                    category: Some("cyclist".into()),
                    boxes: vec![Some(vbox(-1.0)), None, None, None, None, Some(vbox(2.0))],
                },
            ]
        } else {
            vec![]
        },
        interactions: Default::default(),
    }
}

fn scenes() -> Vec<Scene> {
    let mut v = vec![
        scene("seg-a", Some(Split::Train)),
        scene("seg-b", Some(Split::Validation)),
        scene("seg-c", None),
        scene("seg-d", Some(Split::Test)),
    ];
    // A scene with frames but no tracks, and one with no frames at all.
    v.push(Scene {
        id: "empty-tracks".into(),
        source: "synthetic".into(),
        split: None,
        timestamps_us: vec![0, 40_000, 80_000],
        pedestrians: vec![],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    });
    v.push(Scene {
        id: "no-frames".into(),
        source: "synthetic".into(),
        split: None,
        timestamps_us: vec![],
        pedestrians: vec![],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    });
    v[1].vehicles.clear();
    v[2].pedestrians.truncate(1);
    v
}

fn opts(per: usize) -> WriteOptions {
    WriteOptions {
        scenes_per_shard: per,
        ..WriteOptions::default()
    }
}

fn dir_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["", "pedestrians", "vehicles", "frames"] {
        let d = dir.join(sub);
        let mut names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .collect();
        names.sort();
        for p in names {
            let rel = p.strip_prefix(dir).unwrap().display().to_string();
            out.push((rel, std::fs::read(&p).unwrap()));
        }
    }
    out
}

#[test]
fn round_trip_is_exact_across_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let input = scenes();
    let m = write_scenes(&dir, &input, opts(4)).unwrap();
    assert_eq!(m.format, "vehpose-scenes");
    assert_eq!(m.version, 1);
    assert_eq!(m.shards.len(), 2);
    assert_eq!(m.counts.scenes, 6);
    assert_eq!(m.counts.frames, 4 * 6 + 3);
    let peds: usize = input.iter().map(|s| s.pedestrians.len()).sum();
    assert_eq!(m.counts.pedestrian_tracks, peds as u64);
    let rows: usize = input
        .iter()
        .flat_map(|s| &s.pedestrians)
        .map(|t| t.poses.iter().flatten().count())
        .sum();
    assert_eq!(m.counts.pedestrian_rows, rows as u64);
    assert!(m.content_hash.starts_with("sha256:") && m.content_hash.len() == 7 + 64);
    assert_eq!(m.scenes[4].shard, 1);
    assert_eq!(m.scenes[4].row_group, 0);
    assert_eq!(m.scenes[5].start_us, None);
    assert_eq!(m.scenes[0].frame_rate_hz, Some(10.0));
    // 10 Hz and 25 Hz scenes: no nominal rate.
    assert_eq!(m.frame_rate_hz, None);

    let set = SceneSet::open(&dir).unwrap();
    assert_eq!(set.manifest(), &m);
    assert_eq!(set.len(), 6);
    assert!(!set.is_empty());
    assert_eq!(
        set.scene_ids().collect::<Vec<_>>(),
        input.iter().map(|s| s.id.as_str()).collect::<Vec<_>>()
    );
    let back = set.read_all().unwrap();
    assert_eq!(back, input);
    // Bit-exact, including the sign of zero.
    let p = back[0].pedestrians[0].poses[0].unwrap();
    assert_eq!(p[0][0], 0.1 + 0.2);
    assert!(p[0][1] == 0.0 && p[0][1].is_sign_negative());
    assert_eq!(p[0][2], 1e-300);
    // The manifest on disk is exactly what finish returned.
    let on_disk: vehpose_data::format::Manifest =
        serde_json::from_slice(&std::fs::read(dir.join(MANIFEST_FILE)).unwrap()).unwrap();
    assert_eq!(on_disk, m);
}

#[test]
fn same_scenes_give_identical_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let input = scenes();
    write_scenes(&tmp.path().join("a"), &input, opts(2)).unwrap();
    write_scenes(&tmp.path().join("b"), &input, opts(2)).unwrap();
    let a = dir_files(&tmp.path().join("a"));
    let b = dir_files(&tmp.path().join("b"));
    assert_eq!(a.len(), 1 + 3 * 3);
    assert_eq!(a, b);
    let manifest = String::from_utf8(a[0].1.clone()).unwrap();
    assert!(!manifest.contains("created"), "{manifest}");
}

#[test]
fn one_scene_reads_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let input = scenes();
    write_scenes(&dir, &input, opts(3)).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    for i in [3, 0, 5, 4] {
        assert_eq!(set.read_scene(i).unwrap(), input[i]);
    }
    assert!(matches!(set.read_scene(6), Err(Error::Invalid(_))));
    // Without the hash check (files known good) the same scenes come back.
    let set = SceneSet::open_with(&dir, &OpenOptions { verify_hash: false }).unwrap();
    assert_eq!(set.read_scene(2).unwrap(), input[2]);
}

#[test]
fn root_only_reads_keep_roots_boxes_and_presence() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let input = scenes();
    write_scenes(&dir, &input, opts(3)).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    for (i, want) in input.iter().enumerate() {
        let got = set.read_scene_roots(i).unwrap();
        assert_eq!(got, want.roots(), "scene {i}");
        assert_eq!(got.pedestrians.len(), want.pedestrians.len());
    }
}

#[test]
fn concurrent_writer_and_missing_shard() {
    let tmp = tempfile::tempdir().unwrap();
    let input = scenes();
    let dir = tmp.path().join("threads");
    let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
    std::thread::scope(|s| {
        s.spawn(|| w.write_shard(1, &input[3..]).unwrap());
        s.spawn(|| w.write_shard(0, &input[..3]).unwrap());
    });
    assert!(
        w.write_shard(1, &input[..1]).is_err(),
        "a shard index is written once"
    );
    w.finish().unwrap();
    assert_eq!(SceneSet::open(&dir).unwrap().read_all().unwrap(), input);

    // Shard 1 of 0..=2 missing: finish fails and leaves nothing.
    let dir = tmp.path().join("gap");
    let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
    w.write_shard(0, &input[..1]).unwrap();
    w.write_shard(2, &input[2..3]).unwrap();
    let e = w.finish().unwrap_err().to_string();
    assert!(e.contains("shard 1 was not written"), "{e}");
    assert!(!dir.exists());
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "only `threads` is left"
    );

    // Duplicate scene ids across shards are refused.
    let dir = tmp.path().join("dup");
    let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
    w.write_shard(0, &input[..1]).unwrap();
    w.write_shard(1, &input[..1]).unwrap();
    assert!(matches!(w.finish(), Err(Error::Scene { .. })));
    assert!(!dir.exists());
}

#[test]
fn failed_write_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bad");
    let mut input = scenes();
    input[4] = scene("nan", None);
    input[4].pedestrians[1].poses[3].as_mut().unwrap()[7][2] = f64::NAN;
    let e = write_scenes(&dir, &input, opts(2)).unwrap_err();
    assert!(matches!(e, Error::Scene { .. }), "{e}");
    assert!(e.to_string().contains("NaN"), "{e}");
    assert!(!dir.exists());
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "no staging folder left"
    );

    // The same through the writer: a bad shard after good ones, then drop.
    let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
    w.write_shard(0, &input[..2]).unwrap();
    assert!(w.write_shard(1, &input[4..]).is_err());
    drop(w);
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);

    // A track never present cannot be stored: rejected, not dropped.
    let mut s = scene("ghost", None);
    s.pedestrians[0].poses = vec![None; 6];
    let e = write_scenes(&dir, &[s], opts(2)).unwrap_err().to_string();
    assert!(e.contains("not present in any frame"), "{e}");
    assert!(!dir.exists());
}

#[test]
fn existing_folder_needs_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let input = scenes();
    write_scenes(&dir, &input[..2], opts(2)).unwrap();
    let e = write_scenes(&dir, &input, opts(2)).unwrap_err().to_string();
    assert!(e.contains("not empty"), "{e}");
    assert_eq!(SceneSet::open(&dir).unwrap().len(), 2, "left untouched");
    let o = WriteOptions {
        overwrite: true,
        ..opts(2)
    };
    write_scenes(&dir, &input, o.clone()).unwrap();
    assert_eq!(SceneSet::open(&dir).unwrap().read_all().unwrap(), input);
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "old set removed"
    );
    // A folder that is not a scene set is never replaced, even with overwrite.
    let other = tmp.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), b"keep me").unwrap();
    let e = write_scenes(&other, &input, o.clone())
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a vehpose scene set"), "{e}");
    assert_eq!(std::fs::read(other.join("notes.txt")).unwrap(), b"keep me");
    std::fs::remove_dir_all(&other).unwrap();
    // An existing empty folder is fine without overwrite.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    write_scenes(&empty, &input[..1], opts(2)).unwrap();
    // An empty set is a valid set.
    let none = tmp.path().join("none");
    let m = write_scenes(&none, &[], opts(2)).unwrap();
    assert_eq!(m.counts.scenes, 0);
    let set = SceneSet::open(&none).unwrap();
    assert!(set.is_empty());
    assert_eq!(set.read_all().unwrap(), vec![]);
}

#[test]
fn summary_reports_the_set() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let input = scenes();
    write_scenes(&dir, &input, opts(4)).unwrap();
    let s = summarize(&SceneSet::open(&dir).unwrap()).unwrap();
    assert_eq!(s.scenes, 6);
    assert_eq!(s.pedestrian_tracks.total, 2 + 2 + 1 + 2);
    assert_eq!(s.pedestrian_tracks.min, 0);
    assert_eq!(s.pedestrian_tracks.max, 2);
    assert_eq!(s.vehicle_tracks.total, 6);
    // Gaps: p2 has frames 0,1,4 → 2 gaps (2,3); p1 frames 1,3,4,5 → 1 gap (2).
    assert_eq!(s.pedestrian_gap_frames, 3 + 3 + 2 + 3);
    assert_eq!(s.pedestrian_frames, 7 + 7 + 3 + 7);
    assert_eq!(s.vehicle_box_frames, 4 * 3);
    assert_eq!(s.splits["train"], 1);
    assert_eq!(s.splits["none"], 3);
    assert_eq!(s.sources["test"], 4);
    assert_eq!(s.scenes_without_rate, 1);
    assert!((s.total_duration_s - (4.0 * 0.5 + 0.08)).abs() < 1e-12);
    let e = s.extents.unwrap();
    assert_eq!(e.max[1], f64::MAX);
    assert_eq!(e.min[1], -1e308);
    let text = s.to_string();
    for needle in [
        "scenes:             6",
        "gaps",
        "content hash:       sha256:",
        "10 Hz (4 scenes)",
    ] {
        assert!(text.contains(needle), "{needle:?} not in\n{text}");
    }
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["scenes"], 6);
}

#[test]
fn reader_and_writer_are_shareable() {
    fn shareable<T: Send + Sync>() {}
    shareable::<SceneSet>();
    shareable::<SceneSetWriter>();
}

/// Property: any valid scene set — random numbers of scenes, shards, frames, tracks with
/// random gaps, boxes and f64 values of any size — reads back exactly as written, and its
/// content hash checks (60 seeded cases).
#[test]
fn random_scene_sets_round_trip_exactly() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let value = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 {
        match rng.random_range(0..4) {
            0 => rng.random_range(-50.0..50.0),
            1 => rng.random_range(-1e6..1e6),
            2 => f64::from_bits(rng.random_range(0x0010_0000_0000_0000..0x7fe0_0000_0000_0000)),
            _ => -rng.random_range(0.0..1e-3),
        }
    };
    let tmp = tempfile::tempdir().unwrap();
    for case in 0..60 {
        let scenes: Vec<Scene> = (0..rng.random_range(1..5))
            .map(|s| {
                let n = rng.random_range(1..12usize);
                let mut t = rng.random_range(-1_000_000_000i64..1_000_000_000);
                let timestamps_us: Vec<i64> = (0..n)
                    .map(|_| {
                        t += rng.random_range(1..500_000);
                        t
                    })
                    .collect();
                let present = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<bool> {
                    let mut p: Vec<bool> = (0..n).map(|_| rng.random_bool(0.7)).collect();
                    p[rng.random_range(0..n)] = true;
                    p
                };
                let boxes = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<Option<VehicleBox>> {
                    present(rng)
                        .into_iter()
                        .map(|on| {
                            on.then(|| VehicleBox {
                                center: [value(rng), value(rng), value(rng)],
                                length: rng.random_range(0.5..20.0),
                                width: rng.random_range(0.5..3.0),
                                height: rng.random_range(0.5..4.0),
                                heading: rng.random_range(-3.1..3.1),
                            })
                        })
                        .collect()
                };
                Scene {
                    id: format!("case{case}-s{s}"),
                    source: "property".into(),
                    split: [
                        None,
                        Some(Split::Train),
                        Some(Split::Validation),
                        Some(Split::Test),
                    ][rng.random_range(0..4)],
                    timestamps_us,
                    pedestrians: (0..rng.random_range(0..4))
                        .map(|k| PedestrianTrack {
                            id: format!("p{k}"),
                            poses: present(&mut rng)
                                .into_iter()
                                .map(|on| {
                                    on.then(|| {
                                        std::array::from_fn(|_| {
                                            std::array::from_fn(|_| value(&mut rng))
                                        })
                                    })
                                })
                                .collect(),
                        })
                        .collect(),
                    vehicles: (0..rng.random_range(0..4))
                        .map(|k| VehicleTrack {
                            id: format!("v{k}"),
                            category: rng.random_bool(0.5).then(|| "car".to_string()),
                            boxes: boxes(&mut rng),
                        })
                        .collect(),
                    box_tracks: (0..rng.random_range(0..3))
                        .map(|k| BoxTrack {
                            id: format!("b{k}"),
                            category: Some(["pedestrian", "cyclist"][k % 2].to_string()),
                            boxes: boxes(&mut rng),
                        })
                        .collect(),
                    interactions: Default::default(),
                }
            })
            .collect();
        let dir = tmp.path().join(format!("set{case}"));
        write_scenes(&dir, &scenes, opts(rng.random_range(1..4))).unwrap();
        let set = SceneSet::open(&dir).unwrap();
        assert_eq!(set.len(), scenes.len(), "case {case}");
        for (i, s) in scenes.iter().enumerate() {
            assert_eq!(&set.read_scene(i).unwrap(), s, "case {case}, scene {i}");
        }
    }
}

/// A set's skeleton names its pedestrian columns and is recorded in the manifest; a folder
/// without a manifest is recognised by its column names; a file whose columns contradict
/// the manifest, or two files of different skeletons, are refused by name.
#[test]
fn the_skeleton_names_the_columns_and_travels_with_the_set() {
    use vehpose_data::Skeleton;
    let tmp = tempfile::tempdir().unwrap();
    let (mrt, skelmo) = (tmp.path().join("mrt"), tmp.path().join("skelmo"));
    let with = |skeleton| WriteOptions {
        skeleton,
        ..opts(2)
    };
    write_scenes(&mrt, &scenes(), with(Skeleton::Mrt)).unwrap();
    write_scenes(&skelmo, &scenes(), with(Skeleton::Skelmo)).unwrap();
    let manifest = std::fs::read_to_string(skelmo.join(MANIFEST_FILE)).unwrap();
    assert!(manifest.contains("\"skeleton\": \"skelmo\""), "{manifest}");
    // The SPEC §1 skeleton is the default, left out so older manifests read unchanged.
    assert!(
        !std::fs::read_to_string(mrt.join(MANIFEST_FILE))
            .unwrap()
            .contains("skeleton")
    );
    let set = SceneSet::open(&skelmo).unwrap();
    assert_eq!(set.skeleton(), Skeleton::Skelmo);
    assert_eq!(set.read_all().unwrap(), scenes());
    assert_eq!(SceneSet::open(&mrt).unwrap().skeleton(), Skeleton::Mrt);
    let shard = "pedestrians/part-00000.parquet";
    let file = std::fs::File::open(skelmo.join(shard)).unwrap();
    let reader = parquet::file::reader::SerializedFileReader::new(file).unwrap();
    use parquet::file::reader::FileReader;
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    assert!(names.contains(&"spine3_z".to_string()), "{names:?}");
    assert!(!names.contains(&"head_top_z".to_string()));

    // Without a manifest: the column names say which skeleton.
    std::fs::remove_file(skelmo.join(MANIFEST_FILE)).unwrap();
    assert_eq!(
        SceneSet::open(&skelmo).unwrap().skeleton(),
        Skeleton::Skelmo
    );
    // One MRT file among skelmo files: refused, naming both.
    std::fs::copy(
        mrt.join("pedestrians/part-00001.parquet"),
        skelmo.join("pedestrians/part-00001.parquet"),
    )
    .unwrap();
    let Err(e) = SceneSet::open(&skelmo) else {
        panic!("a set of two skeletons opened");
    };
    let e = e.to_string();
    assert!(
        e.contains("part-00001.parquet") && e.contains("one skeleton"),
        "{e}"
    );

    // A manifest that says skelmo over MRT columns.
    let text = std::fs::read_to_string(mrt.join(MANIFEST_FILE)).unwrap();
    let text = text.replacen("\"counts\"", "\"skeleton\": \"skelmo\",\n  \"counts\"", 1);
    std::fs::write(mrt.join(MANIFEST_FILE), text).unwrap();
    let set = SceneSet::open(&mrt).unwrap();
    let Err(e) = set.read_scene(0) else {
        panic!("columns contradicting the manifest were read");
    };
    let e = e.to_string();
    assert!(e.contains("mrt skeleton") && e.contains("skelmo"), "{e}");
}
