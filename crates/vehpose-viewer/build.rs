//! Bundles the viewer's JavaScript (three.js and `web/src`) with npm and esbuild into
//! `$OUT_DIR/viewer.js`, which the crate embeds, so the binary serves the viewer offline.
//!
//! The npm project is copied into `$OUT_DIR` and installed there from its lockfile
//! (`npm ci`), so the source tree stays clean. `VEHPOSE_VIEWER_JS=FILE` uses a bundle made
//! elsewhere (`npm run build` in `web/`) instead, for machines without Node.js.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let manifest =
        PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let out_dir = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let web = manifest.join("web");
    for f in ["package.json", "package-lock.json", "src", "index.html"] {
        println!("cargo:rerun-if-changed=web/{f}");
    }
    println!("cargo:rerun-if-env-changed=VEHPOSE_VIEWER_JS");
    let bundle = out_dir.join("viewer.js");

    if let Some(prebuilt) = env::var_os("VEHPOSE_VIEWER_JS") {
        let prebuilt = PathBuf::from(prebuilt);
        if let Err(e) = fs::copy(&prebuilt, &bundle) {
            fail(&format!("VEHPOSE_VIEWER_JS={}: {e}", prebuilt.display()));
        }
        println!("cargo:rustc-env=VEHPOSE_VIEWER_NODE_MODULES=");
        return;
    }

    let work = out_dir.join("web");
    copy_tree(&web.join("src"), &work.join("src"));
    for f in ["package.json", "package-lock.json"] {
        copy(&web.join(f), &work.join(f));
    }
    // Install only when the lockfile changed since the last install in this folder.
    let lock = fs::read(work.join("package-lock.json")).unwrap_or_default();
    let stamp = work.join("node_modules").join(".vehpose-installed-lock");
    if fs::read(&stamp).ok().as_deref() != Some(&lock[..]) {
        run(
            Command::new(npm())
                .args([
                    "ci",
                    "--no-audit",
                    "--no-fund",
                    "--ignore-scripts",
                    "--loglevel=error",
                ])
                .current_dir(&work),
            "npm ci",
        );
        if let Err(e) = fs::write(&stamp, &lock) {
            fail(&format!("{}: {e}", stamp.display()));
        }
    }
    // The browser tests drive Chromium with the installed playwright-core.
    println!(
        "cargo:rustc-env=VEHPOSE_VIEWER_NODE_MODULES={}",
        work.join("node_modules").display()
    );
    let esbuild = work
        .join("node_modules")
        .join("esbuild")
        .join("bin")
        .join("esbuild");
    run(
        Command::new("node")
            .arg(&esbuild)
            .args([
                "src/main.js",
                "--bundle",
                "--minify",
                "--format=iife",
                "--target=es2020",
                "--legal-comments=eof",
                "--log-level=warning",
            ])
            .arg(format!("--outfile={}", bundle.display()))
            .current_dir(&work),
        "esbuild",
    );
}

fn npm() -> &'static str {
    if cfg!(windows) { "npm.cmd" } else { "npm" }
}

fn run(cmd: &mut Command, what: &str) {
    match cmd.status() {
        Ok(s) if s.success() => {}
        Ok(s) => fail(&format!(
            "{what} failed ({s}) in {:?}",
            cmd.get_current_dir()
        )),
        Err(e) => fail(&format!(
            "could not start {:?} for {what}: {e}. The viewer bundles three.js from the npm \
             registry at build time and needs Node.js (18 or newer) and npm on PATH; or set \
             VEHPOSE_VIEWER_JS to a bundle made by `npm ci && npm run build` in \
             crates/vehpose-viewer/web",
            cmd.get_program()
        )),
    }
}

fn copy(from: &Path, to: &Path) {
    if let Some(dir) = to.parent() {
        let _ = fs::create_dir_all(dir);
    }
    // Leave an unchanged file alone so its timestamp does not trigger a rebuild.
    if fs::read(from).ok() == fs::read(to).ok() && to.exists() {
        return;
    }
    if let Err(e) = fs::copy(from, to) {
        fail(&format!(
            "copying {} to {}: {e}",
            from.display(),
            to.display()
        ));
    }
}

fn copy_tree(from: &Path, to: &Path) {
    let entries = fs::read_dir(from).unwrap_or_else(|e| fail(&format!("{}: {e}", from.display())));
    for entry in entries.flatten() {
        let path = entry.path();
        let target = to.join(entry.file_name());
        if path.is_dir() {
            copy_tree(&path, &target);
        } else {
            copy(&path, &target);
        }
    }
}

fn fail(message: &str) -> ! {
    eprintln!("error: vehpose-viewer build: {message}");
    panic!("vehpose-viewer build: {message}");
}
