//! What every end-to-end test of the binary shares: running `vehpose` and reading its output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `vehpose` binary built for these tests with `args` (logs at warn).
pub fn vehpose(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vehpose"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run vehpose")
}

/// Standard output then standard error, as text.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `../shared/data/real` beside the repository, located from this crate's folder, or
/// `None` (saying so) when it is absent: tests that read it skip.
#[allow(dead_code)] // not every test file reads the real data
pub fn real() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: the real sample data folder {} is absent",
            dir.display()
        );
        None
    }
}
