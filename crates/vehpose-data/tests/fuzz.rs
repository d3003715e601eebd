//! Seeded mutation fuzzing of the byte- and text-level readers (issue 16): truncations,
//! byte flips, length fields set to huge values, deleted and duplicated chunks of valid
//! inputs. Every mutation must give a clean error or a valid result, never a panic. The
//! real sample files are used where `../shared/data/real/` exists, small fixtures always.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use vehpose_data::import::{av2, bvh, mrt, waymo_v2, womd};

mod common;

/// A small deterministic generator (SplitMix64): the cases are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One mutation of `base`: a truncation, byte flips, a huge decimal or binary number
/// written over some bytes, a deleted or a duplicated chunk.
fn mutate(base: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = base.to_vec();
    let n = b.len().max(1);
    match rng.below(6) {
        0 => b.truncate(rng.below(n)),
        1 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(n);
                if i < b.len() {
                    b[i] ^= 1 << rng.below(8);
                }
            }
        }
        2 => {
            let huge: &[&[u8]] = &[
                b"99999999999999999999",
                b"18446744073709551615",
                b"-1",
                b"1e308",
                b"NaN",
                &[0xff; 8],
            ];
            let h = huge[rng.below(huge.len())];
            let i = rng.below(n);
            b.splice(i..(i + h.len()).min(b.len()), h.iter().copied());
        }
        3 => {
            let i = rng.below(n);
            let j = (i + 1 + rng.below(64)).min(b.len());
            b.drain(i..j);
        }
        4 => {
            let i = rng.below(n);
            let j = (i + 1 + rng.below(256)).min(b.len());
            let chunk = b[i..j].to_vec();
            b.splice(i..i, chunk);
        }
        _ => {
            // A digit changed: numbers and counts in text formats.
            let digits: Vec<usize> = (0..b.len()).filter(|&i| b[i].is_ascii_digit()).collect();
            if !digits.is_empty() {
                let i = digits[rng.below(digits.len())];
                b[i] = b'0' + rng.below(10) as u8;
            }
        }
    }
    b
}

/// Runs `read` on `cases` mutations of `base` written to `path`; returns how many were
/// read without an error. A panic fails the test with the seed of the case.
fn fuzz(name: &str, base: &[u8], path: &Path, cases: usize, read: impl Fn(&Path) -> bool) {
    let mut rng = Rng(0x5eed ^ base.len() as u64);
    let started = std::time::Instant::now();
    let mut ok = 0;
    for case in 0..cases {
        let bytes = mutate(base, &mut rng);
        std::fs::write(path, &bytes).unwrap();
        match catch_unwind(AssertUnwindSafe(|| read(path))) {
            Ok(true) => ok += 1,
            Ok(false) => {}
            Err(_) => {
                let keep = path.with_extension(format!("panic-{case}"));
                std::fs::write(&keep, &bytes).unwrap();
                panic!(
                    "{name}: mutation {case} panicked (input kept at {})",
                    keep.display()
                );
            }
        }
    }
    eprintln!(
        "{name}: {cases} mutations, {ok} read, {} refused, {:.2} s",
        cases - ok,
        started.elapsed().as_secs_f64()
    );
}

fn real(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/real")
        .join(rel);
    if p.is_file() {
        Some(p)
    } else {
        eprintln!("skipped the real file {rel}: ../shared/data/real is absent");
        None
    }
}

/// A BVH of the header and the first `frames` frames of `text` (the count rewritten).
fn bvh_head(text: &str, frames: usize) -> String {
    let (head, motion) = text.split_once("MOTION").unwrap();
    let lines: Vec<&str> = motion.lines().collect();
    let time = lines.iter().find(|l| l.starts_with("Frame Time")).unwrap();
    let first = lines
        .iter()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 1;
    let rows = &lines[first..(first + frames).min(lines.len())];
    format!(
        "{head}MOTION\nFrames: {}\n{time}\n{}\n",
        rows.len(),
        rows.join("\n")
    )
}

const SMALL_BVH: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine { OFFSET 0 2 0 CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Head { OFFSET 0 8 0 CHANNELS 3 Zrotation Yrotation Xrotation
      End Site { OFFSET 0 2 0 } } }
}
MOTION
Frames: 2
Frame Time: 0.5
0 18 0 0 0 0 0 0 0 0 0 0
1 18 0 0 90 0 0 0 0 0 5 0
";

#[test]
fn bvh_mutations_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("m.bvh");
    let read = |p: &Path| {
        bvh::read(p).is_ok_and(|m| {
            // The conversion may refuse the skeleton; it must not panic either.
            let _ = m.poses(&bvh::BvhOptions::default());
            true
        })
    };
    fuzz("bvh fixture", SMALL_BVH.as_bytes(), &path, 2000, read);
    if let Some(p) = real("cmu-mocap/131_01.bvh") {
        let text = std::fs::read_to_string(p).unwrap();
        fuzz(
            "bvh 131_01 (20 frames)",
            bvh_head(&text, 20).as_bytes(),
            &path,
            1000,
            read,
        );
    }
}

#[test]
fn npy_mutations_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("m.npy");
    let mut base = Vec::new();
    {
        use npyz::WriterBuilder;
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[1, 2, 3, 45])
            .writer(&mut base)
            .begin_nd()
            .unwrap();
        w.extend((0..270).map(|i| i as f64 * 0.01)).unwrap();
        w.finish().unwrap();
    }
    let opts = mrt::MrtOptions {
        fps: 25.0,
        unit_scale: 1.0,
    };
    fuzz("npy fixture", &base, &path, 2000, |p| {
        mrt::import(&[p.to_path_buf()], &opts).is_ok()
    });
}

/// The real TFRecord's records, mutated inside the payload with the checksums written anew,
/// so that the protobuf decoding and the conversion see the damage (a flipped byte alone is
/// caught by the checksum).
#[test]
fn tfrecord_mutations_never_panic() {
    let Some(p) = real("waymo/motion/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("m.tfrecord");
    let bytes = std::fs::read(&p).unwrap();
    // Raw mutations: the framing must refuse them cleanly.
    fuzz("tfrecord framing", &bytes, &path, 200, |p| {
        womd::read_tfrecords(p).is_ok()
    });
    let payload = womd::read_tfrecords(&p).unwrap().remove(0).1;
    let frame = |data: &[u8]| {
        let mut out = Vec::new();
        let len = (data.len() as u64).to_le_bytes();
        out.extend(len);
        out.extend(womd::masked_crc(&len).to_le_bytes());
        out.extend(data);
        out.extend(womd::masked_crc(data).to_le_bytes());
        out
    };
    let mut rng = Rng(77);
    let started = std::time::Instant::now();
    let cases = 150;
    for case in 0..cases {
        std::fs::write(&path, frame(&mutate(&payload, &mut rng))).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            let _ = womd::import(std::slice::from_ref(&path));
        }));
        assert!(r.is_ok(), "tfrecord payload mutation {case} panicked");
    }
    eprintln!(
        "tfrecord payloads: {cases} mutations, {:.2} s",
        started.elapsed().as_secs_f64()
    );
}

/// A scene set's Parquet shards, mutated one file at a time: opening (without the content
/// hash, which would refuse them all) and reading every scene gives an error or scenes.
#[test]
fn scene_set_shard_mutations_never_panic() {
    use vehpose_data::format::{OpenOptions, SceneSet};
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    synth_set(&good, 2, 4.0, 4.0);
    for table in ["pedestrians", "vehicles", "frames"] {
        let file = std::fs::read_dir(good.join(table))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "parquet"))
            .unwrap();
        let base = std::fs::read(&file).unwrap();
        let set_dir = tmp.path().join(format!("m-{table}"));
        copy_dir(&good, &set_dir);
        let target = set_dir.join(file.strip_prefix(&good).unwrap());
        fuzz(
            &format!("scene set {table} shard"),
            &base,
            &target,
            300,
            |_| {
                SceneSet::open_with(&set_dir, &OpenOptions { verify_hash: false })
                    .is_ok_and(|set| (0..set.len()).all(|i| set.read_scene(i).is_ok()))
            },
        );
    }
}

/// A small synthetic scene set at `dir`: `scenes` scenes of `duration_s` seconds with about
/// `pedestrians` pedestrians each.
fn synth_set(dir: &Path, scenes: usize, duration_s: f64, pedestrians: f64) {
    use vehpose_data::format::WriteOptions;
    use vehpose_data::synth::{SynthConfig, generate_set};
    let cfg = SynthConfig {
        scenes,
        duration_s,
        pedestrians_per_scene: pedestrians,
        ..SynthConfig::default()
    };
    generate_set(&cfg, dir, WriteOptions::default()).unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            // Read and written, not copied: the shared data are read-only, and so would be
            // a copy of their permissions.
            std::fs::write(dest, std::fs::read(e.path()).unwrap()).unwrap();
        }
    }
}

/// A sample set's files (a condition's index and sample table, the window store's index,
/// keys and shard), mutated one at a time: opening and reading every sample gives an error
/// or samples.
#[test]
fn sample_set_mutations_never_panic() {
    use vehpose_data::format::SceneSet;
    use vehpose_data::samples::{Condition, SampleSet};
    use vehpose_data::scene::Split;
    use vehpose_data::segment::{Protocol, SegmentConfig, SegmentSetOptions, segment_set};
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    synth_set(&scenes, 3, 5.0, 6.0);
    let set = SceneSet::open(&scenes).unwrap();
    let good = tmp.path().join("good");
    let seg = SegmentConfig {
        max_peds: 1,
        max_vehicles: 1,
        ..SegmentConfig::new(Protocol::by_name("native10hz").unwrap())
    };
    let opts = SegmentSetOptions {
        split_fractions: [0.4, 0.3],
        ..SegmentSetOptions::default()
    };
    segment_set(&set, &seg, &good, &opts).unwrap();
    let condition = Condition { np: 1, k: 1 };
    let read_all = |dir: &Path| {
        [Split::Train, Split::Validation, Split::Test]
            .iter()
            .all(|&split| {
                SampleSet::open(dir, condition, split).is_ok_and(|s| {
                    let all: Vec<usize> = (0..s.len()).collect();
                    all.chunks(16).all(|c| s.batch(c).is_ok())
                        && all.iter().all(|&i| s.key(i).is_ok())
                })
            })
    };
    assert!(read_all(&good), "the unmutated set reads");
    let mut files = Vec::new();
    let mut stack = vec![good.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p
                .components()
                .any(|c| c.as_os_str() == "np1_k1" || c.as_os_str() == "windows")
                && p.parent()
                    .and_then(|q| q.file_name())
                    .is_some_and(|n| n == "train")
            {
                files.push(p);
            }
        }
    }
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    // One flipped byte in the data of a window shard, its keys or a sample table: refused
    // by the content hashes in the indexes (the values changed silently before).
    for file in files.iter().filter(|f| {
        f.extension().is_some_and(|x| x == "safetensors")
            || f.to_string_lossy().ends_with(".keys.json")
    }) {
        let rel = file.strip_prefix(&good).unwrap();
        let dir = tmp.path().join("flipped");
        let _ = std::fs::remove_dir_all(&dir);
        copy_dir(&good, &dir);
        let mut bytes = std::fs::read(file).unwrap();
        let i = bytes.len() - 9;
        bytes[i] ^= 0x04;
        std::fs::write(dir.join(rel), bytes).unwrap();
        let e = SampleSet::open(&dir, condition, Split::Train)
            .and_then(|s| (0..s.len()).try_for_each(|i| s.key(i).map(drop)))
            .err()
            .unwrap_or_else(|| panic!("{}: a flipped byte was read", rel.display()))
            .to_string();
        assert!(e.contains("content hash mismatch"), "{e}");
    }
    for file in files {
        let rel = file.strip_prefix(&good).unwrap().to_path_buf();
        let dir = tmp
            .path()
            .join(format!("m-{}", rel.display()).replace('/', "_"));
        copy_dir(&good, &dir);
        let base = std::fs::read(&file).unwrap();
        fuzz(
            &format!("samples {}", rel.display()),
            &base,
            &dir.join(&rel),
            300,
            |_| read_all(&dir),
        );
    }
}

/// The real Argoverse 2 log's two Feather tables, mutated one at a time: the import gives an
/// error or scenes.
#[test]
fn feather_mutations_never_panic() {
    let Some(ann) = real("argoverse2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76/annotations.feather")
    else {
        return;
    };
    let log = ann.parent().unwrap();
    for (file, cases) in [(av2::ANNOTATIONS, 300), (av2::EGO_POSES, 300)] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("log");
        copy_dir(log, &dir);
        let base = std::fs::read(log.join(file)).unwrap();
        fuzz(
            &format!("feather {file}"),
            &base,
            &dir.join(file),
            cases,
            |_| av2::import(std::slice::from_ref(&dir)).is_ok(),
        );
    }
}

/// Waymo Perception v2 Parquet: the real `vehicle_pose` file alone and a fixture
/// `lidar_box` + `vehicle_pose` pair, mutated one file at a time: an error or scenes.
#[test]
fn waymo_v2_parquet_mutations_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let fixture = common::waymo_fixture(&tmp.path().join("fixture"), false);
    let mut cases = vec![
        (
            "lidar_box",
            fixture.clone(),
            fixture.lidar_box.clone().unwrap(),
        ),
        (
            "vehicle_pose",
            fixture.clone(),
            fixture.vehicle_pose.clone(),
        ),
    ];
    if let Some(p) = real("waymo/v2/vehicle_pose/10023947602400723454_1120_000_1140_000.parquet") {
        let vp = tmp.path().join("real.parquet");
        std::fs::write(&vp, std::fs::read(&p).unwrap()).unwrap();
        let seg = waymo_v2::SegmentFiles {
            lidar_box: None,
            vehicle_pose: vp.clone(),
        };
        cases.push(("real vehicle_pose", seg, vp));
    }
    for (name, seg, target) in cases {
        let base = std::fs::read(&target).unwrap();
        fuzz(&format!("waymo v2 {name}"), &base, &target, 300, |_| {
            waymo_v2::import(std::slice::from_ref(&seg), None).is_ok()
        });
        std::fs::write(&target, base).unwrap();
    }
}
