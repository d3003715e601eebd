//! End to end: `vehpose real-set` on `../shared/data/real` (skipped, saying so, when it is
//! absent), its default `--real`, and the message when that default does not exist.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{s, text, vehpose};

/// The workspace root (the folder `../shared/data/real` is relative to).
fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `vehpose ARGS` run in the folder `cwd`.
fn vehpose_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vehpose"))
        .args(args)
        .current_dir(cwd)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run vehpose")
}

#[test]
fn real_set_builds_from_the_default_folder_and_prints_the_counts() {
    let real = workspace().join("../shared/data/real");
    if !real.is_dir() {
        eprintln!(
            "skipped: the real sample data folder {} is absent",
            real.display()
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("real-set");
    // No --real: the default ../shared/data/real of the workspace root.
    let o = vehpose_in(&workspace(), &["real-set", "--out", s(&out)]);
    let t = text(&o);
    println!("{t}");
    assert!(o.status.success(), "{t}");
    for log in [
        "637f20cafde22ff8",
        "3bffdcff-c3a7-38b6-a0f2-64196d130958",
        "adcf7d18-0510-35b0-a2fa-b4cea13a6d76",
    ] {
        assert!(t.contains(&format!("log {log} ")), "{t}");
    }
    assert!(t.contains("N_p \\ K"), "{t}");
    assert!(t.contains("wrote ") && t.contains(" s\n"), "{t}");
    assert!(out.join("real_set.json").is_file());
    assert!(out.join("samples/np1_k2/test/index.json").is_file());
    // Again without --overwrite: refused, naming the flag; with it: replaced.
    let o = vehpose_in(&workspace(), &["real-set", "--out", s(&out)]);
    assert!(
        !o.status.success() && text(&o).contains("--overwrite"),
        "{}",
        text(&o)
    );
    let o = vehpose_in(
        &workspace(),
        &[
            "real-set",
            "--real",
            s(&real),
            "--out",
            s(&out),
            "--overwrite",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn real_set_without_the_default_folder_asks_for_real() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path().join("a/b");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = tmp.path().join("out");
    let o = vehpose_in(&cwd, &["real-set", "--out", s(&out)]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("--real DIR is required") && t.contains("../shared/data/real"),
        "{t}"
    );
    assert!(!out.exists());
    // A folder without logs: the error names it.
    let o = vehpose(&["real-set", "--real", s(&cwd), "--out", s(&out)]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains(s(&cwd)) && t.contains("no driving log"), "{t}");
    assert!(!out.exists());
}
