//! The segmentation pipeline end to end on hand-built scenes: samples written per condition
//! and split, read back through the memory-mapped loader, counts that match the groups, and
//! the empty-input cases.

use vehpose_data::format::{SceneSet, WriteOptions, write_scenes};
use vehpose_data::geometry::VehicleBox;
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::{PedestrianTrack, Scene, Split, VehicleTrack};
use vehpose_data::segment::{
    Protocol, SegmentConfig, SegmentSetOptions, build_sample, read_report, scene_groups,
    segment_set, table1_csv, table1_markdown,
};
use vehpose_data::skeleton::Pose;

fn tiny() -> Protocol {
    Protocol {
        name: "tiny".into(),
        fps: 10.0,
        t_in: 4,
        t_out: 2,
        horizons: vec![1, 2],
        resampling: Default::default(),
    }
}

fn pose(x: f64, y: f64) -> Pose {
    let mut p = [[0.0; 3]; 15];
    for (j, q) in p.iter_mut().enumerate() {
        *q = [x + 0.01 * j as f64, y, 0.9 + 0.05 * j as f64];
    }
    p
}

/// A scene of `n` frames at 10 Hz: pedestrians walking along x at different y, vehicles
/// parked at the given x positions.
fn scene(id: &str, n: usize, peds: &[f64], vehs: &[f64]) -> Scene {
    Scene {
        id: id.into(),
        source: "test".into(),
        split: None,
        timestamps_us: (0..n as i64).map(|t| t * 100_000).collect(),
        pedestrians: peds
            .iter()
            .enumerate()
            .map(|(i, &y)| PedestrianTrack {
                id: format!("p{i}"),
                poses: (0..n).map(|t| Some(pose(0.1 * t as f64, y))).collect(),
            })
            .collect(),
        vehicles: vehs
            .iter()
            .enumerate()
            .map(|(i, &x)| VehicleTrack {
                id: format!("v{i}"),
                category: Some("car".into()),
                boxes: vec![
                    Some(VehicleBox {
                        center: [x, 5.0, 0.8],
                        length: 4.5,
                        width: 1.9,
                        height: 1.6,
                        heading: 0.0,
                    });
                    n
                ],
            })
            .collect(),
        box_tracks: vec![],
        interactions: Default::default(),
    }
}

fn cfg() -> SegmentConfig {
    SegmentConfig {
        max_peds: 3,
        max_vehicles: 2,
        ..SegmentConfig::new(tiny())
    }
}

/// Six scenes of 12 frames with three pedestrians and two parked vehicles at `dir/scenes`,
/// segmented with [`cfg`] (half train, a quarter validation) into `dir/samples`.
fn segmented(
    dir: &std::path::Path,
) -> (
    std::path::PathBuf,
    vehpose_data::report::SegmentationReport,
    SceneSet,
    Vec<Scene>,
) {
    let scenes: Vec<Scene> = (0..6)
        .map(|i| scene(&format!("s{i}"), 12, &[0.0, 1.0, 2.5], &[3.0, 40.0]))
        .collect();
    let scene_dir = dir.join("scenes");
    write_scenes(&scene_dir, &scenes, WriteOptions::default()).unwrap();
    let set = SceneSet::open(&scene_dir).unwrap();
    let out = dir.join("samples");
    let opts = SegmentSetOptions {
        split_fractions: [0.5, 0.25],
        ..SegmentSetOptions::default()
    };
    let report = segment_set(&set, &cfg(), &out, &opts).unwrap();
    (out, report, set, scenes)
}

#[test]
fn samples_are_written_read_back_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, report, set, scenes) = segmented(tmp.path());
    // 12 frames, windows of 6 with stride 6 → 2 windows per scene; 3 pedestrians give
    // 3 singles, the pairs {0,1}, {1,2} (2's nearest is 1) and one triple per window.
    // One vehicle (x = 3, ~5 m away) is within 15 m, the other (x = 40) is not.
    let total = |np: usize, k: usize| {
        [Split::Train, Split::Validation, Split::Test]
            .iter()
            .map(|&s| report.count(np, k, s, 15.0))
            .sum::<usize>()
    };
    assert_eq!(total(1, 0), 6 * 2 * 3);
    assert_eq!(total(2, 0), 6 * 2 * 2);
    assert_eq!(total(3, 0), 6 * 2);
    assert_eq!(total(1, 1), 6 * 2 * 3);
    assert_eq!(total(1, 2), 0, "the far vehicle is not selected at 15 m");
    // ... but it is at 30 m (Figure 3's largest threshold: 40 m is still too far).
    assert_eq!(report.count(1, 2, Split::Train, 30.0), 0);
    let scenes_in = |s: &str| report.scenes_per_split.get(s).copied().unwrap_or(0);
    assert_eq!(
        scenes_in("train") + scenes_in("validation") + scenes_in("test"),
        6
    );
    assert_eq!(read_report(&out).unwrap(), report);

    // The written sets agree with the counts and hold normalised samples.
    for np in 1..=3 {
        for k in 0..=2 {
            let mut n = 0;
            for split in [Split::Train, Split::Validation, Split::Test] {
                let s = SampleSet::open(&out, Condition { np, k }, split).unwrap();
                assert_eq!(s.len(), report.count(np, k, split, 15.0));
                assert_eq!(s.index().source_manifest_hash, set.manifest().content_hash);
                n += s.len();
                for i in 0..s.len() {
                    let d = s.get(i).unwrap();
                    assert_eq!(d.poses.len(), np * 6 * 45);
                    assert_eq!(d.corners.len(), k * 6 * 24);
                    // Mean root at the last observed frame (3) is the origin.
                    let mut m = [0.0f32; 3];
                    for p in 0..np {
                        let o = (p * 6 + 3) * 45;
                        for (a, ma) in m.iter_mut().enumerate() {
                            *ma += d.poses[o + a] / np as f32;
                        }
                    }
                    assert!(m.iter().all(|v| v.abs() < 1e-5), "{m:?}");
                    let key = s.key(i).unwrap();
                    assert_eq!(key.pedestrians.len(), np);
                    assert_eq!(key.vehicles.len(), k);
                    // The sample built from the window store is the one `build_sample`
                    // makes from the scene directly.
                    let sc = scenes.iter().find(|x| x.id == key.scene).unwrap();
                    let ids = |g: &vehpose_data::segment::Group| -> Vec<String> {
                        g.pedestrians
                            .iter()
                            .map(|&p| sc.pedestrians[p].id.clone())
                            .collect()
                    };
                    let groups = scene_groups(sc, &cfg());
                    let g = groups
                        .iter()
                        .find(|g| g.start == key.start && ids(g) == key.pedestrians)
                        .unwrap();
                    let want = build_sample(sc, g, k, 15.0, &tiny()).unwrap();
                    assert_eq!(want.vehicles, key.vehicles);
                    assert_eq!(want.offset, d.offset);
                    let close = |a: &[f32], b: &[f32]| {
                        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
                    };
                    assert!(close(&want.poses, &d.poses), "poses of sample {i}");
                    assert!(close(&want.corners, &d.corners), "corners of sample {i}");
                }
                if s.len() >= 2 {
                    let b = s.batch(&[1, 0]).unwrap();
                    assert_eq!(b.size, 2);
                    assert_eq!(b.poses[..np * 6 * 45], s.get(1).unwrap().poses[..]);
                }
            }
            assert_eq!(n, total(np, k));
        }
    }
    let md = table1_markdown(&report);
    assert!(md.contains("| K \\ N_p |") && md.contains(" + "), "{md}");
    let csv = table1_csv(&report);
    assert_eq!(csv.lines().count(), 1 + 3 * 3);
}

#[test]
fn counting_only_gives_the_same_report_and_writes_no_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes: Vec<Scene> = (0..4)
        .map(|i| {
            scene(
                &format!("s{i}"),
                12,
                &[0.0, 1.0, 2.5, 30.0],
                &[3.0, 12.0, 40.0],
            )
        })
        .collect();
    let dir = tmp.path().join("scenes");
    write_scenes(&dir, &scenes, WriteOptions::default()).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let full = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("full"),
        &SegmentSetOptions::default(),
    )
    .unwrap();
    let opts = SegmentSetOptions {
        counts_only: true,
        ..SegmentSetOptions::default()
    };
    let counted = segment_set(&set, &cfg(), &tmp.path().join("counted"), &opts).unwrap();
    assert_eq!(full, counted);
    assert!(full.counts.iter().any(|c| c.count > 0));
    let names: Vec<String> = std::fs::read_dir(tmp.path().join("counted"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["segmentation.json"]);
}

#[test]
fn damaged_sample_sets_give_errors_that_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes: Vec<Scene> = (0..2)
        .map(|i| scene(&format!("s{i}"), 12, &[0.0, 1.0], &[3.0]))
        .collect();
    let dir = tmp.path().join("scenes");
    write_scenes(&dir, &scenes, WriteOptions::default()).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let out = tmp.path().join("samples");
    let opts = SegmentSetOptions {
        split_fractions: [1.0, 0.0],
        ..SegmentSetOptions::default()
    };
    segment_set(&set, &cfg(), &out, &opts).unwrap();
    let c = Condition { np: 2, k: 1 };
    let n = SampleSet::open(&out, c, Split::Train).unwrap().len();
    assert!(n > 0);
    // A condition the folder does not hold is named with the ones it does.
    let have = vehpose_data::samples::conditions_in(&out, Split::Train);
    assert!(have.contains(&c), "{have:?}");
    let e = SampleSet::open(&out, Condition { np: 9, k: 9 }, Split::Train)
        .err()
        .expect("no such condition")
        .to_string();
    let listed = have
        .iter()
        .map(|c| format!("{},{}", c.np, c.k))
        .collect::<Vec<_>>()
        .join(" ");
    assert!(
        e.contains("no train samples of condition 9,9") && e.ends_with(&listed),
        "{e}"
    );
    // The message of opening the damaged set.
    let open_err = || {
        SampleSet::open(&out, c, Split::Train)
            .err()
            .expect("the damaged set opened")
            .to_string()
    };
    // An index that claims more samples than its file holds.
    let index = out.join("np2_k1/train/index.json");
    let text = std::fs::read_to_string(&index).unwrap();
    let bad = text.replace(&format!("\"count\": {n}"), &format!("\"count\": {}", n + 1));
    assert_ne!(bad, text);
    std::fs::write(&index, bad).unwrap();
    let e = open_err();
    assert!(
        e.contains("index.json") && e.contains(&format!("({n} in the report)")),
        "{e}"
    );
    // Without the segmentation report to compare with, the sample table's shape refuses it.
    let report = out.join("segmentation.json");
    let report_text = std::fs::read(&report).unwrap();
    std::fs::remove_file(&report).unwrap();
    let e = open_err();
    assert!(
        e.contains("samples.safetensors") && e.contains("window"),
        "{e}"
    );
    std::fs::write(&report, report_text).unwrap();
    std::fs::write(&index, &text).unwrap();
    // An edited radius: the index no longer agrees with the report.
    let bad = text.replace("\"group_radius\": 18.0", "\"group_radius\": 9.0");
    assert_ne!(bad, text);
    std::fs::write(&index, bad).unwrap();
    let e = open_err();
    assert!(e.contains("radii 9 and 15 m"), "{e}");
    std::fs::write(&index, &text).unwrap();
    // A window store whose shard is missing.
    let shard = out.join("windows/train/shard-00000.safetensors");
    std::fs::remove_file(&shard).unwrap();
    let e = open_err();
    assert!(e.contains("shard-00000.safetensors"), "{e}");
}

#[test]
fn segmentation_is_deterministic_and_splits_are_by_scene() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes: Vec<Scene> = (0..10)
        .map(|i| scene(&format!("s{i}"), 12, &[0.0, 1.0], &[3.0]))
        .collect();
    let dir = tmp.path().join("scenes");
    write_scenes(&dir, &scenes, WriteOptions::default()).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let a = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("a"),
        &SegmentSetOptions::default(),
    )
    .unwrap();
    let b = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("b"),
        &SegmentSetOptions::default(),
    )
    .unwrap();
    assert_eq!(a, b);
    let c = Condition { np: 1, k: 1 };
    let mut seen = std::collections::HashMap::new();
    for split in [Split::Train, Split::Validation, Split::Test] {
        let s = SampleSet::open(&tmp.path().join("a"), c, split).unwrap();
        for i in 0..s.len() {
            let scene = s.key(i).unwrap().scene;
            assert_eq!(
                *seen.entry(scene).or_insert(split),
                split,
                "a scene in two splits"
            );
        }
        let fa = std::fs::read(
            tmp.path()
                .join("a/np1_k1")
                .join(split.as_str())
                .join("index.json"),
        );
        let fb = std::fs::read(
            tmp.path()
                .join("b/np1_k1")
                .join(split.as_str())
                .join("index.json"),
        );
        assert_eq!(fa.unwrap(), fb.unwrap());
    }
    assert_eq!(seen.len(), 10);
}

#[test]
fn empty_inputs_give_clear_messages_and_valid_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    // An empty scene set is an error that names the folder.
    let empty = tmp.path().join("empty");
    write_scenes(&empty, &[], WriteOptions::default()).unwrap();
    let set = SceneSet::open(&empty).unwrap();
    let e = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("o1"),
        &SegmentSetOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no scenes") && e.contains("empty"), "{e}");
    assert!(!tmp.path().join("o1").exists(), "no partial output");

    // Scenes without pedestrians: a valid output with zero samples and a note.
    let dir = tmp.path().join("nopeds");
    write_scenes(
        &dir,
        &[scene("a", 12, &[], &[3.0])],
        WriteOptions::default(),
    )
    .unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let r = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("o2"),
        &SegmentSetOptions::default(),
    )
    .unwrap();
    assert!(r.counts.iter().all(|c| c.count == 0));
    assert!(
        r.notes.iter().any(|n| n.contains("no pedestrian")),
        "{:?}",
        r.notes
    );
    let s = SampleSet::open(
        &tmp.path().join("o2"),
        Condition { np: 1, k: 0 },
        Split::Train,
    );
    assert!(s.unwrap().is_empty());

    // A protocol longer than every scene: empty but valid, and says why.
    let dir = tmp.path().join("short");
    write_scenes(&dir, &[scene("a", 4, &[0.0], &[])], WriteOptions::default()).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    let r = segment_set(
        &set,
        &cfg(),
        &tmp.path().join("o3"),
        &SegmentSetOptions::default(),
    )
    .unwrap();
    assert!(r.counts.iter().all(|c| c.count == 0));
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("no scene is long enough")),
        "{:?}",
        r.notes
    );
}

/// The TBIFormer export: one array per split of the reference's shape, each sample centred
/// on its group's mean pelvis (+0.9 m) with y up, the vehicles under the same transform,
/// their augmentation 109 copies per sample with the original first; the folder is
/// replaced only with `overwrite`.
#[test]
fn the_tbiformer_export_writes_the_references_arrays() {
    use vehpose_data::export::{ExportOptions, export_tbiformer};
    let tmp = tempfile::tempdir().unwrap();
    let (samples, ..) = segmented(tmp.path());
    let c = Condition { np: 2, k: 1 };
    let train = SampleSet::open(&samples, c, Split::Train).unwrap();
    let out = tmp.path().join("export");
    let report = export_tbiformer(&samples, c, &out, &ExportOptions::default()).unwrap();
    assert_eq!(report.files.len(), 6);
    let read = |name: &str| -> (Vec<u64>, Vec<f32>) {
        let bytes = std::fs::read(out.join(name)).unwrap();
        let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
        let shape = npy.shape().to_vec();
        (shape, npy.into_vec::<f32>().unwrap())
    };
    let (shape, poses) = read("train_2_6_15.npy");
    assert_eq!(shape, vec![train.len() as u64, 2, 6, 45]);
    let (vshape, corners) = read("train_2_6_vehicles_1.npy");
    assert_eq!(vshape, vec![train.len() as u64, 1, 6, 8, 3]);
    for (i, sample) in poses.chunks_exact(2 * 6 * 45).enumerate() {
        // The mean pelvis: x 0, height (y after the swap) 0.9, depth (z) 0.
        let mut mean = [0.0f64; 3];
        for q in sample.chunks_exact(45) {
            for a in 0..3 {
                mean[a] += q[a] as f64 / 12.0;
            }
        }
        assert!(mean[0].abs() < 1e-5 && (mean[1] - 0.9).abs() < 1e-5 && mean[2].abs() < 1e-5);
        // Pelvis → joint 8 is +0.4 m up in the scenes (z), so +0.4 on y here.
        let s = train.get(i).unwrap();
        assert!(((sample[8 * 3 + 1] - sample[1]) - (s.poses[8 * 3 + 2] - s.poses[2])).abs() < 1e-6);
        // A corner keeps its place relative to the pelvis, axes swapped.
        let k0 = &corners[i * 6 * 24..];
        for a in 0..3 {
            let want = s.corners[[0, 2, 1][a]] - s.poses[[0, 2, 1][a]];
            assert!(((k0[a] - sample[a]) - want).abs() < 1e-5, "axis {a}");
        }
    }
    // Augmented: 109 copies per sample, the original first.
    let again = tmp.path().join("export");
    assert!(export_tbiformer(&samples, c, &again, &ExportOptions::default()).is_err());
    let aug = ExportOptions {
        augment: Some(1),
        overwrite: true,
    };
    export_tbiformer(&samples, c, &again, &aug).unwrap();
    let (ashape, apos) = read("train_2_6_15.npy");
    assert_eq!(ashape[0], 109 * train.len() as u64);
    assert_eq!(&apos[..2 * 6 * 45], &poses[..2 * 6 * 45]);
    assert!(
        std::fs::read_to_string(out.join("export.json"))
            .unwrap()
            .contains("\"augment_seed\": 1")
    );
}
