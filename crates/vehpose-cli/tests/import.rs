//! End-to-end tests of `vehpose import` and `vehpose lift`: each real sample imported and
//! inspected (tests skip, saying so, when `../shared/data/real` is absent), an MRT array
//! written here, and bad input (non-zero exit, a message naming the file and the record, no
//! output folder, no staging folder left behind).

use std::path::Path;

mod common;
use common::{real, s, text, vehpose};

/// Runs `vehpose import ARGS --out OUT`, then `inspect OUT`; returns the inspect text.
fn import_and_inspect(args: &[&str], out: &Path) -> String {
    let mut all: Vec<&str> = vec!["import"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", s(out)]);
    let o = vehpose(&all);
    assert!(o.status.success(), "{}", text(&o));
    println!("{}", text(&o));
    let o = vehpose(&["inspect", s(out)]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    println!("{t}");
    t
}

fn line<'a>(t: &'a str, key: &str) -> &'a str {
    t.lines()
        .find(|l| l.trim_start().starts_with(key))
        .unwrap_or_else(|| panic!("no line {key:?} in\n{t}"))
}

fn no_leftovers(dir: &Path) {
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("staging"))
        .collect();
    assert!(names.is_empty(), "staging folders left: {names:?}");
}

#[test]
fn import_womd_and_inspect() {
    let Some(real) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("womd");
    let f = real.join("waymo/motion/motion_data_one_scenario.tfrecord");
    let t = import_and_inspect(&["womd", s(&f)], &out);
    assert!(line(&t, "scenes:").ends_with(" 1"), "{t}");
    assert!(line(&t, "frame rate:").contains("nominal 10"), "{t}");
    assert!(line(&t, "frames:").contains(" 91 "), "{t}");
    assert!(line(&t, "vehicle tracks:").contains(" 70 "), "{t}");
    assert!(line(&t, "pedestrian tracks:").contains(" 0 "), "{t}");
    assert!(
        line(&t, "box-only tracks:").contains("13 (cyclist 3, pedestrian 10"),
        "{t}"
    );
    assert!(line(&t, "sources:").contains("womd 1"), "{t}");
}

#[test]
fn import_av2_lift_and_inspect() {
    let Some(real) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("av2");
    let log = real.join("argoverse2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    let t = import_and_inspect(&["av2", s(&log)], &out);
    assert!(line(&t, "vehicle tracks:").contains(" 54 "), "{t}");
    assert!(
        line(&t, "box-only tracks:").contains("38 (pedestrian 38"),
        "{t}"
    );
    assert!(line(&t, "frames:").contains(" 156 "), "{t}");
    assert!(line(&t, "frame rate:").contains("nominal 10"), "{t}");

    let lifted = tmp.path().join("lifted");
    let cmu = real.join("cmu-mocap");
    let o = vehpose(&[
        "lift",
        "--motion",
        s(&cmu.join("131_01.bvh")),
        s(&cmu.join("131_02.bvh")),
        "--scenes",
        s(&out),
        "--out",
        s(&lifted),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("lifted 38 pedestrian(s) in 1 scene(s)"),
        "{}",
        text(&o)
    );
    let o = vehpose(&["inspect", s(&lifted)]);
    let t = text(&o);
    println!("{t}");
    assert!(line(&t, "pedestrian tracks:").contains(" 38 "), "{t}");
    assert!(line(&t, "vehicle tracks:").contains(" 54 "), "{t}");
    assert!(line(&t, "sources:").contains("av2+lift 1"), "{t}");
    // The lifted set segments into samples with real vehicles around real trajectories.
    let samples = tmp.path().join("samples");
    let o = vehpose(&[
        "segment",
        "--scenes",
        s(&lifted),
        "--out",
        s(&samples),
        "--protocol",
        "native10hz",
        "--counts-only",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    println!("{}", text(&o));
}

#[test]
fn import_waymo_v2_vehicle_pose_and_inspect() {
    let Some(real) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("wv2");
    let vp = real.join("waymo/v2/vehicle_pose/10023947602400723454_1120_000_1140_000.parquet");
    let t = import_and_inspect(&["waymo-v2", "--vehicle-pose", s(&vp)], &out);
    assert!(line(&t, "frames:").contains(" 199 "), "{t}");
    assert!(line(&t, "frame rate:").contains("nominal 10"), "{t}");
    // The dataset-folder form finds the same segment.
    let out2 = tmp.path().join("wv2b");
    let t2 = import_and_inspect(&["waymo-v2", s(&real.join("waymo/v2"))], &out2);
    assert!(line(&t2, "frames:").contains(" 199 "), "{t2}");
}

#[test]
fn import_bvh_two_people_as_one_scene() {
    let Some(real) = real() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bvh");
    let dir = real.join("cmu-mocap/two-person");
    let t = import_and_inspect(&["bvh", s(&dir), "--one-scene", "cmu_22_23_08"], &out);
    assert!(line(&t, "scenes:").ends_with(" 1"), "{t}");
    assert!(line(&t, "pedestrian tracks:").contains(" 2 "), "{t}");
    assert!(line(&t, "frames:").contains(" 227 "), "{t}");
    assert!(line(&t, "frame rate:").contains("120"), "{t}");
    // One scene per file without --one-scene.
    let out2 = tmp.path().join("bvh2");
    let t = import_and_inspect(&["bvh", s(&dir)], &out2);
    assert!(line(&t, "scenes:").ends_with(" 2"), "{t}");
}

/// A float64 C-order .npy file (format version 1.0).
fn write_npy(path: &Path, shape: &[usize], values: &[f64]) {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn import_mrt_array_and_inspect_then_nan_fails_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let npy = tmp.path().join("mrt.npy");
    // 3 scenes × 2 persons × 30 frames, standing people (y up) 1 m apart.
    let (ns, np, nf) = (3, 2, 30);
    let mut v = Vec::with_capacity(ns * np * nf * 45);
    for _ in 0..ns {
        for p in 0..np {
            for f in 0..nf {
                for j in 0..15 {
                    v.extend_from_slice(&[p as f64 + 0.01 * f as f64, 0.1 * j as f64, 0.0]);
                }
            }
        }
    }
    write_npy(&npy, &[ns, np, nf, 45], &v);
    let out = tmp.path().join("mrt");
    let t = import_and_inspect(&["mrt", s(&npy), "--fps", "15"], &out);
    assert!(line(&t, "scenes:").ends_with(" 3"), "{t}");
    assert!(line(&t, "pedestrian tracks:").contains(" 6 "), "{t}");
    assert!(line(&t, "frame rate:").contains("nominal 15 Hz"), "{t}");
    assert!(line(&t, "pedestrian frames:").contains(" 180 "), "{t}");

    v[45 * 31 + 7] = f64::NAN;
    write_npy(&npy, &[ns, np, nf, 45], &v);
    let bad = tmp.path().join("bad");
    let o = vehpose(&["import", "mrt", s(&npy), "--fps", "15", "--out", s(&bad)]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains(s(&npy))
            && t.contains("scene 0, person 1, frame 1, joint 2")
            && t.contains("NaN"),
        "{t}"
    );
    assert!(!bad.exists());
    no_leftovers(tmp.path());
}

#[test]
fn bad_womd_record_fails_with_file_and_record_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    // A record whose payload checksum is wrong, then one cut short.
    let payload = b"\x2a\x01x".to_vec();
    let len = (payload.len() as u64).to_le_bytes();
    let mut bytes = len.to_vec();
    // The length checksum (masked CRC-32C of the 8 length bytes) is computed by vehpose
    // itself in the library tests; here a zero checksum must be caught.
    bytes.extend_from_slice(&[0, 0, 0, 0]);
    bytes.extend_from_slice(&payload);
    bytes.extend_from_slice(&[0, 0, 0, 0]);
    let f = tmp.path().join("bad.tfrecord");
    std::fs::write(&f, &bytes).unwrap();
    let out = tmp.path().join("out");
    let o = vehpose(&["import", "womd", s(&f), "--out", s(&out)]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains(s(&f))
            && t.contains("record 0 (byte offset 0)")
            && t.contains("checksum mismatch"),
        "{t}"
    );
    assert!(!out.exists());

    std::fs::write(&f, &bytes[..10]).unwrap();
    let o = vehpose(&["import", "womd", s(&f), "--out", s(&out)]);
    assert!(!o.status.success());
    assert!(text(&o).contains("truncated record header"), "{}", text(&o));
    assert!(!out.exists());

    if let Some(real) = real() {
        let mut b =
            std::fs::read(real.join("waymo/motion/motion_data_one_scenario.tfrecord")).unwrap();
        let k = b.len() - 100;
        b[k] ^= 0x01;
        std::fs::write(&f, &b).unwrap();
        let o = vehpose(&["import", "womd", s(&f), "--out", s(&out)]);
        assert!(!o.status.success());
        assert!(
            text(&o).contains("payload checksum mismatch"),
            "{}",
            text(&o)
        );
        b.truncate(b.len() - 2);
        std::fs::write(&f, &b).unwrap();
        let o = vehpose(&["import", "womd", s(&f), "--out", s(&out)]);
        assert!(!o.status.success());
        assert!(
            text(&o).contains("record 0 (byte offset 0): truncated record"),
            "{}",
            text(&o)
        );
        assert!(!out.exists());
    }
    no_leftovers(tmp.path());
}

#[test]
fn bad_av2_and_waymo_inputs_fail_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // A log folder without its files.
    let log = tmp.path().join("log");
    std::fs::create_dir(&log).unwrap();
    let o = vehpose(&["import", "av2", s(&log), "--out", s(&out)]);
    assert!(!o.status.success());
    assert!(text(&o).contains("annotations.feather"), "{}", text(&o));
    // A Parquet file that is not a vehicle_pose file (a scene set's frames table).
    let set = tmp.path().join("set");
    let o = vehpose(&[
        "synth",
        "--scenes",
        "1",
        "--duration",
        "1",
        "--out",
        s(&set),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let frames = set.join("frames/part-00000.parquet");
    let o = vehpose(&[
        "import",
        "waymo-v2",
        "--vehicle-pose",
        s(&frames),
        "--out",
        s(&out),
    ]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains(s(&frames)) && t.contains("missing column `key.segment_context_name`"),
        "{t}"
    );
    assert!(!out.exists());
    no_leftovers(tmp.path());
}
