//! `real_set::build_real_set` on the real sample files of `../shared/data/real` (skipped,
//! saying so, when that folder is absent), and its errors on folders without logs or motion.

mod common;
use common::real;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vehpose_data::real_set::{RealSetOptions, build_real_set, read_report};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;

/// Every file under `dir` (relative path → bytes).
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Whether `parent` holds a hidden staging or temporary folder (a half-written output).
fn leftovers(parent: &Path) -> Vec<String> {
    std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

const AV2_LOGS: [&str; 2] = [
    "3bffdcff-c3a7-38b6-a0f2-64196d130958",
    "adcf7d18-0510-35b0-a2fa-b4cea13a6d76",
];
const WOMD_FILE: &str = "waymo/motion/motion_data_one_scenario.tfrecord";
const WOMD_SCENARIO: &str = "637f20cafde22ff8";

#[test]
fn the_shared_real_data_gives_a_test_only_set_deterministically() {
    let Some(real) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("real-set");
    let opts = RealSetOptions::new(&real);
    let t0 = std::time::Instant::now();
    let report = build_real_set(&opts, &out).unwrap();
    println!("{report}");
    println!("built in {:.2} s", t0.elapsed().as_secs_f64());

    // Every log of the shared folder, named, and the inputs left out with a reason.
    let names = report.log_names();
    for log in AV2_LOGS {
        assert!(names.contains(&log), "{names:?}");
    }
    assert!(names.contains(&WOMD_SCENARIO), "{names:?}");
    assert_eq!(report.logs.len(), 3, "{names:?}");
    let womd = report.sources.iter().find(|s| s.source == "womd").unwrap();
    assert_eq!(womd.inputs, vec![WOMD_FILE.to_string()]);
    let av2 = report.sources.iter().find(|s| s.source == "av2").unwrap();
    assert_eq!(
        av2.inputs,
        AV2_LOGS
            .iter()
            .map(|l| format!("argoverse2/{l}"))
            .collect::<Vec<_>>()
    );
    assert!(
        !report.sources.iter().any(|s| s.source == "waymo-v2"),
        "the v2 segment has no boxes"
    );
    assert!(
        report
            .skipped
            .iter()
            .any(|s| s.source == "waymo-v2" && s.input.contains("vehicle_pose")),
        "{:?}",
        report.skipped
    );
    assert_eq!(
        report.motion.files,
        vec!["cmu-mocap/131_01.bvh", "cmu-mocap/131_02.bvh"]
    );
    assert_eq!(
        report
            .skipped
            .iter()
            .filter(|s| s.input.starts_with("cmu-mocap/two-person/"))
            .count(),
        2
    );
    // The lift gave every box-only pedestrian a body (38 + 2 in the AV2 logs, 10 in WOMD).
    assert_eq!(av2.box_pedestrians, 40);
    assert_eq!(av2.pedestrians_lifted, 40);
    assert_eq!(womd.pedestrians_lifted, 10);

    // Samples: many at N_p = 1, K = 2, all in the test split.
    let n12 = report.test_samples(1, 2);
    assert!(n12 > 200, "{n12} test samples at N_p=1 K=2");
    for c in &report.samples {
        assert_eq!((c.train, c.validation), (0, 0), "{c:?}");
    }
    assert!(report.logs.iter().all(|l| l.split == Split::Test));
    let per_log: usize = report
        .logs
        .iter()
        .map(|l| {
            l.samples
                .iter()
                .find(|c| c.np == 1 && c.k == 2)
                .unwrap()
                .test
        })
        .sum();
    assert_eq!(per_log, n12);
    let samples = out.join("samples");
    let set = SampleSet::open(&samples, Condition { np: 1, k: 2 }, Split::Test).unwrap();
    assert_eq!(set.len(), n12);
    for split in [Split::Train, Split::Validation] {
        let index: serde_json::Value = serde_json::from_slice(
            &std::fs::read(
                samples
                    .join("np1_k2")
                    .join(split.as_str())
                    .join("index.json"),
            )
            .unwrap(),
        )
        .unwrap();
        assert_eq!(index["count"], 0, "{split}");
    }
    // The report on disk is the one returned.
    assert_eq!(read_report(&out).unwrap(), report);
    assert!(out.join("scenes/manifest.json").is_file());

    // A second run gives the same bytes.
    let out2 = tmp.path().join("again");
    let report2 = build_real_set(&opts, &out2).unwrap();
    assert_eq!(report2, report);
    let (a, b) = (files(&out), files(&out2));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the same files"
    );
    for (k, v) in &a {
        assert!(v == &b[k], "{} differs between two runs", k.display());
    }

    // An existing set is kept without overwrite, and replaced with it.
    let err = build_real_set(&opts, &out).unwrap_err().to_string();
    assert!(err.contains("--overwrite"), "{err}");
    let again = RealSetOptions {
        overwrite: true,
        ..opts.clone()
    };
    build_real_set(&again, &out).unwrap();
    assert_eq!(files(&out), a);
    assert!(
        leftovers(tmp.path()).is_empty(),
        "{:?}",
        leftovers(tmp.path())
    );
}

#[test]
fn a_folder_without_logs_or_motion_is_an_error_that_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let real = tmp.path().join("real");
    // Only two-person motion capture and a v2 segment without boxes: nothing to lift.
    std::fs::create_dir_all(real.join("cmu-mocap/two-person")).unwrap();
    std::fs::write(real.join("cmu-mocap/two-person/22_08.bvh"), "HIERARCHY\n").unwrap();
    std::fs::write(real.join("notes.txt"), "mine").unwrap();
    let out = tmp.path().join("out");
    let err = build_real_set(&RealSetOptions::new(&real), &out)
        .unwrap_err()
        .to_string();
    println!("{err}");
    assert!(err.contains(&real.display().to_string()), "{err}");
    assert!(err.contains("no driving log"), "{err}");
    assert!(!out.exists() && leftovers(tmp.path()).is_empty());

    // An absent folder.
    let err = build_real_set(&RealSetOptions::new(tmp.path().join("nowhere")), &out)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nowhere") && err.contains("does not exist"),
        "{err}"
    );

    // Logs but no usable motion capture (the real AV2 log, copied in).
    let Some(shared) = real_av2_log() else { return };
    let log = real.join("argoverse2").join(AV2_LOGS[1]);
    std::fs::create_dir_all(&log).unwrap();
    for f in ["annotations.feather", "city_SE3_egovehicle.feather"] {
        std::fs::copy(shared.join(f), log.join(f)).unwrap();
    }
    let err = build_real_set(&RealSetOptions::new(&real), &out)
        .unwrap_err()
        .to_string();
    println!("{err}");
    assert!(err.contains(&real.display().to_string()), "{err}");
    assert!(
        err.contains("no BVH") && err.contains("two-person"),
        "{err}"
    );
    assert!(!out.exists() && leftovers(tmp.path()).is_empty());
}

fn real_av2_log() -> Option<PathBuf> {
    Some(real()?.join("argoverse2").join(AV2_LOGS[1]))
}

/// A Waymo v2 root found below `--real`: the segment with its `lidar_box` file is imported
/// and lifted, the one with only `vehicle_pose` is left out, saying why.
#[test]
fn waymo_v2_segments_with_boxes_go_in_and_those_without_are_left_out() {
    let Some(shared) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let real = tmp.path().join("mine");
    let v2 = real.join("somewhere/v2");
    std::fs::create_dir_all(v2.join("vehicle_pose")).unwrap();
    std::fs::create_dir_all(v2.join("lidar_box")).unwrap();
    let ts = common::times(3);
    common::write_vehicle_pose(&v2.join("vehicle_pose/seg.parquet"), &ts, false);
    common::write_parquet(
        &v2.join("lidar_box/seg.parquet"),
        common::lidar_columns(&ts),
    );
    common::write_vehicle_pose(&v2.join("vehicle_pose/poses-only.parquet"), &ts, false);
    std::fs::create_dir_all(real.join("mocap")).unwrap();
    for f in ["131_01.bvh", "131_02.bvh"] {
        std::fs::copy(shared.join("cmu-mocap").join(f), real.join("mocap").join(f)).unwrap();
    }
    let out = tmp.path().join("out");
    let report = build_real_set(&RealSetOptions::new(&real), &out).unwrap();
    println!("{report}");
    assert_eq!(report.sources.len(), 1);
    let src = &report.sources[0];
    assert_eq!(src.source, "waymo-v2");
    assert_eq!(src.inputs, vec!["somewhere/v2/lidar_box/seg.parquet"]);
    assert_eq!(src.pedestrians_lifted, 1);
    assert_eq!(report.log_names(), vec![common::SEG]);
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    assert_eq!(
        report.skipped[0].input,
        "somewhere/v2/vehicle_pose/poses-only.parquet"
    );
    // Three frames are no window: no samples, and the segmentation says so.
    assert_eq!(report.test_samples(1, 0), 0);
    assert!(
        report.notes.iter().any(|n| n.contains("long enough")),
        "{:?}",
        report.notes
    );
    assert!(out.join("samples/segmentation.json").is_file());
}
