//! Careless and hostile input through the binary (issue 16): each case a clean error (exit
//! 1 and a message naming what is wrong), or a quiet end, and never a panic (exit 101) or
//! a user's file lost.

use std::io::Read;
use std::process::{Command, Stdio};

mod common;
use common::{s, text, vehpose};

/// A panic exits with 101 and prints "panicked"; a clean error exits with 1.
fn assert_clean_error(o: &std::process::Output, needle: &str) {
    let t = text(o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(!t.contains("panicked"), "{t}");
    assert!(t.contains(needle), "expected `{needle}` in: {t}");
}

fn small_scene_set(dir: &std::path::Path) {
    let o = vehpose(&[
        "synth",
        "--scenes",
        "2",
        "--seed",
        "3",
        "--duration",
        "5",
        "--out",
        s(dir),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

/// `vehpose segment` of `scenes` into `out` with the native 10 Hz protocol.
fn segment_native(scenes: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    vehpose(&[
        "segment",
        "--scenes",
        s(scenes),
        "--protocol",
        "native10hz",
        "--out",
        s(out),
    ])
}

#[test]
fn split_fractions_and_frame_rates_out_of_range_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    small_scene_set(&scenes);
    for split in ["1.5,0.5", "-0.5,0.5", "0.7,0.4", "nan,0.1"] {
        let out = tmp.path().join("samples");
        let o = vehpose(&[
            "segment",
            "--scenes",
            s(&scenes),
            "--out",
            s(&out),
            &format!("--split={split}"),
        ]);
        assert_clean_error(&o, "split fractions");
        assert!(!out.exists(), "{split}: an output was left");
    }
    // A good segmentation writes every file with one mode (the window shards were 0600).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let out = tmp.path().join("good");
        let o = segment_native(&scenes, &out);
        assert!(o.status.success(), "{}", text(&o));
        let mut modes = std::collections::BTreeMap::new();
        let mut stack = vec![out.clone()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let e = e.unwrap();
                let meta = e.metadata().unwrap();
                if meta.is_dir() {
                    stack.push(e.path());
                } else {
                    modes
                        .entry(meta.permissions().mode() & 0o777)
                        .or_insert_with(Vec::new)
                        .push(e.path());
                }
            }
        }
        assert_eq!(modes.len(), 1, "files of several modes: {modes:?}");
    }
    for fps in ["1e6", "1001", "0", "inf"] {
        let out = tmp.path().join("resampled");
        let o = vehpose(&[
            "resample",
            "--scenes",
            s(&scenes),
            "--fps",
            fps,
            "--out",
            s(&out),
        ]);
        assert_clean_error(&o, "frame rate");
        assert!(!out.exists(), "{fps}: an output was left");
    }
}

/// `vehpose inspect … | head -1`: the reader goes away before the output is written. The
/// command ends (by SIGPIPE, as `cat` does) without a panic message.
/// A negative number after an option is its value, so the library's range check answers
/// (clap alone would call `-1` an unexpected argument).
#[test]
fn negative_values_reach_the_range_checks() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scenes");
    let o = vehpose(&[
        "synth",
        "--scenes",
        "2",
        "--duration",
        "-1",
        "--out",
        s(&out),
    ]);
    // The message names the flag typed, not the library's field (`duration_s`).
    assert_clean_error(&o, "--duration must be in (0, 3600] seconds, got -1");
    let o = vehpose(&[
        "synth",
        "--scenes",
        "2",
        "--pedestrians",
        "-3",
        "--out",
        s(&out),
    ]);
    assert_clean_error(&o, "--pedestrians must be in [0, 1000], got -3");
    assert!(!out.exists());
    // A flag after an option is still a flag: `--out -v` is not a folder named "-v".
    let o = vehpose(&["synth", "--scenes", "2", "--out", "-v"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

/// A count of samples to show of 0 is refused by clap (exit 2) naming the option; the
/// library shows at least one, so `--first 0` used to show one sample without a word.
#[test]
fn zero_samples_to_show_is_refused() {
    let cases = [
        ("view --run r --first 0", "--first"),
        (
            "view --run r --baseline b --most-different 0",
            "--most-different",
        ),
        (
            "view --run r --stream f --scenes s --riskiest 0",
            "--riskiest",
        ),
        (
            "viz --run r --baseline b --most-different 0 --out x.png",
            "--most-different",
        ),
    ];
    for (line, option) in cases {
        let args: Vec<&str> = line.split_whitespace().collect();
        let o = vehpose(&args);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{line}: {t}");
        assert!(
            t.contains(option) && t.contains("0 samples would show nothing"),
            "{line}: {t}"
        );
    }
}

/// A seed, condition or grouping given twice would be trained and counted twice (a spread
/// over repeats); it is refused before anything is read or trained.
#[test]
fn repeated_seeds_conditions_and_groupings_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (samples, out) = (tmp.path().join("none"), tmp.path().join("out"));
    let cases: [(&[&str], &str); 4] = [
        (
            &["compare", "--arm", "a=full", "--seeds", "1,2,1"],
            "seed 1 is given twice",
        ),
        (&["grid", "--np", "1,2", "--k", "3,3"], "K 3 is given twice"),
        (&["grid", "--np", "2,2", "--k", "1"], "N_p 2 is given twice"),
        (
            &["ablate", "--groups", "4,2,4"],
            "corner grouping 4 is given twice",
        ),
    ];
    for (args, needle) in cases {
        let mut all = args.to_vec();
        all.extend(["--samples", s(&samples), "--out", s(&out)]);
        assert_clean_error(&vehpose(&all), needle);
    }
}

#[test]
fn a_closed_output_pipe_ends_the_command_quietly() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    small_scene_set(&scenes);
    let mut child = Command::new(env!("CARGO_BIN_EXE_vehpose"))
        .args(["inspect", s(&scenes)])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert_ne!(status.code(), Some(101), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// `demo --out` a folder of the user's: refused before anything is written, the user's
/// file intact; `--overwrite` is the way in.
#[test]
fn the_demo_does_not_write_into_a_users_folder_without_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let mine = tmp.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "my notes").unwrap();
    let o = vehpose(&["demo", "--quick", "--out", s(&mine)]);
    assert_clean_error(&o, "--overwrite");
    let left: Vec<_> = std::fs::read_dir(&mine).unwrap().collect();
    assert_eq!(left.len(), 1, "the demo wrote into the user's folder");
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "my notes"
    );
}

/// A zero-length TFRecord holds no scenario: an error, not an empty scene set with exit 0.
#[test]
fn an_empty_input_is_an_error_not_an_empty_scene_set() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("empty.tfrecord");
    std::fs::write(&f, b"").unwrap();
    let out = tmp.path().join("scenes");
    let o = vehpose(&["import", "womd", s(&f), "--out", s(&out)]);
    assert_clean_error(&o, "holds no frames");
    assert!(!out.exists());
}

/// A flipped byte in a scene shard: segmentation refuses the set by default (its content
/// hash), instead of cutting other samples with exit 0; `--no-verify` skips the check.
#[test]
fn segmentation_checks_the_scene_sets_content_by_default() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    small_scene_set(&scenes);
    let shard = std::fs::read_dir(scenes.join("pedestrians"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "parquet"))
        .unwrap();
    let mut bytes = std::fs::read(&shard).unwrap();
    let i = bytes.len() / 2;
    bytes[i] ^= 0x10;
    std::fs::write(&shard, bytes).unwrap();
    let out = tmp.path().join("samples");
    let o = segment_native(&scenes, &out);
    assert_clean_error(&o, "content hash mismatch");
    assert!(!out.exists());
}

/// `--overwrite` over a scene set or a segmentation output that also holds a user's file:
/// refused, naming the file, with the earlier output and the file intact; without the file
/// the same command replaces the output.
#[test]
fn overwrite_never_deletes_files_vehpose_did_not_write() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    small_scene_set(&scenes);
    let samples = tmp.path().join("samples");
    assert!(segment_native(&scenes, &samples).status.success());
    for dir in [&scenes, &samples] {
        std::fs::write(dir.join("notes.txt"), "my notes").unwrap();
    }
    let resynth = || {
        vehpose(&[
            "synth",
            "--scenes",
            "1",
            "--duration",
            "5",
            "--out",
            s(&scenes),
            "--overwrite",
        ])
    };
    let resegment = || {
        vehpose(&[
            "segment",
            "--scenes",
            s(&scenes),
            "--protocol",
            "native10hz",
            "--out",
            s(&samples),
            "--overwrite",
        ])
    };
    assert_clean_error(&resynth(), "notes.txt");
    assert_clean_error(&resegment(), "notes.txt");
    for (dir, marker) in [(&scenes, "manifest.json"), (&samples, "segmentation.json")] {
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
            "my notes"
        );
        assert!(
            dir.join(marker).is_file(),
            "{} lost its output",
            dir.display()
        );
        std::fs::remove_file(dir.join("notes.txt")).unwrap();
    }
    let o = resynth();
    assert!(o.status.success(), "{}", text(&o));
    let o = resegment();
    assert!(o.status.success(), "{}", text(&o));
}
