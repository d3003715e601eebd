//! End-to-end tests of the `vehpose` binary: the commands a user runs, and the errors a
//! user sees on bad input (non-zero exit, a message naming the problem, no partial output).

use std::path::Path;

mod common;
use common::{s, text, vehpose};

#[test]
fn synth_then_inspect_then_resample() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scenes");
    let o = vehpose(&[
        "synth",
        "--scenes",
        "3",
        "--seed",
        "5",
        "--fps",
        "25",
        "--duration",
        "6",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("vehicle-triggered"), "{}", text(&o));
    assert!(out.join("manifest.json").is_file());

    let o = vehpose(&["inspect", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("scenes") && t.contains("25"), "{t}");

    let o = vehpose(&["inspect", "--json", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON summary");
    assert!(v.is_object());

    let low = tmp.path().join("low");
    let o = vehpose(&[
        "resample",
        "--scenes",
        s(&out),
        "--fps",
        "10",
        "--out",
        s(&low),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = vehpose(&["inspect", "--json", s(&low)]);
    assert!(o.status.success(), "{}", text(&o));

    // Segmentation at Waymo's native rate resamples the 25 fps scenes; counting only
    // gives the same counts and writes no sample set.
    let samples = tmp.path().join("samples");
    let o = vehpose(&[
        "segment",
        "--scenes",
        s(&out),
        "--protocol",
        "native10hz",
        "--out",
        s(&samples),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(samples.join("windows/train/index.json").is_file());
    let counted = tmp.path().join("counted");
    let o = vehpose(&[
        "segment",
        "--scenes",
        s(&out),
        "--protocol",
        "native10hz",
        "--out",
        s(&counted),
        "--counts-only",
        "--verify",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!counted.join("windows").exists());
    let report = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("segmentation.json")).unwrap()).unwrap()
    };
    assert_eq!(report(&samples)["counts"], report(&counted)["counts"]);
    let o = vehpose(&["stats", "--samples", s(&counted)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(counted.join("figure3.png").is_file());
}

#[test]
fn inspect_of_a_missing_folder_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no-such-set");
    let o = vehpose(&["inspect", s(&missing)]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no-such-set"), "{}", text(&o));
}

/// `--backend` of a backend this build lacks is refused, naming the feature that brings it
/// and the backends there are; an unknown name is refused by clap with the list.
#[test]
fn a_backend_not_compiled_in_is_refused_with_the_feature_to_build() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, compiled) in [
        ("tch", cfg!(feature = "tch")),
        ("wgpu", cfg!(feature = "wgpu")),
        ("cuda", cfg!(feature = "cuda")),
    ] {
        if compiled {
            continue;
        }
        let o = vehpose(&["--backend", name, "eval", "--run", s(tmp.path())]);
        assert!(!o.status.success());
        let t = text(&o);
        assert!(
            t.contains(&format!("the {name} backend is not compiled"))
                && t.contains(&format!("--features {name}"))
                && t.contains("flex"),
            "{t}"
        );
    }
    let o = vehpose(&["--backend", "metal", "eval", "--run", s(tmp.path())]);
    assert!(!o.status.success());
    assert!(text(&o).contains("flex, tch, wgpu, cuda"), "{}", text(&o));
}

#[test]
fn bad_parameters_fail_without_output() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bad");
    let o = vehpose(&["synth", "--scenes", "2", "--fps", "0", "--out", s(&out)]);
    assert!(!o.status.success());
    assert!(text(&o).to_lowercase().contains("fps") || text(&o).contains("frame rate"));
    assert!(!out.exists(), "no partial output");
    // Only the output folder was requested: nothing else appears next to it either.
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

#[test]
fn an_existing_output_is_not_overwritten_by_accident() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("set");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let o = vehpose(&[
        "synth",
        "--scenes",
        "1",
        "--duration",
        "3",
        "--out",
        s(&out),
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
}

#[test]
fn model_prints_each_variant_and_its_parameter_count() {
    let o = vehpose(&["model"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    for (name, params) in [
        ("tbiformer", 1_336_037),
        ("vehicle-center", 1_340_005),
        ("no-trpe", 1_422_821),
        ("full", 1_424_101),
    ] {
        assert!(t.contains(&format!("variant: {name}\n")), "{t}");
        assert!(t.contains(&format!("parameters: {params}\n")), "{t}");
    }
    let o = vehpose(&["model", "--variant", "full", "--groups", "5"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--groups"), "{}", text(&o));
    let o = vehpose(&["model", "--variant", "transformer"]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("invalid value 'transformer'") && t.contains("vehicle-center"),
        "{t}"
    );
}
