//! Output folders that appear whole or not at all: everything is written into a hidden
//! staging folder beside the target, then published by one rename. Dropping an unpublished
//! [`StagedDir`] removes what it wrote, so a failed command never leaves a partial output.
//! An earlier output is replaced only when it holds nothing but what vehpose writes there
//! ([`OutputKind`]), so `--overwrite` cannot delete a user's own files.

use crate::error::{Error, Result};
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

static STAGING_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A kind of output folder: the file that marks one, and the entries vehpose writes at its
/// top level. With `--overwrite`, a folder is replaced only when it holds the marker and
/// nothing but these entries: a user's notes beside a run or a scene set are never deleted
/// with it.
#[derive(Debug, Clone, Copy)]
pub struct OutputKind {
    /// What it is, for messages ("scene set").
    pub name: &'static str,
    /// The file whose presence marks a folder as this kind of output.
    pub marker: &'static str,
    /// The names of the entries vehpose writes there (glob patterns: `eval-*.json`).
    pub entries: &'static [&'static str],
}

impl OutputKind {
    /// Whether vehpose writes an entry named `name` in this kind of folder: one of
    /// [`entries`](Self::entries), or the hidden staging folder, temporary file or
    /// set-aside copy of one (`.<entry>.staging-<pid>-<n>`, as [`hidden_sibling`] names
    /// them) that a killed process left behind.
    pub fn owns(&self, name: &str) -> bool {
        let matches = |n: &str| {
            self.entries.iter().any(|p| {
                glob::Pattern::new(p)
                    .expect("OutputKind entries are valid glob patterns")
                    .matches(n)
            })
        };
        if matches(name) {
            return true;
        }
        let Some(hidden) = name.strip_prefix('.') else {
            return false;
        };
        let mut parts = hidden.rsplitn(3, '-');
        let (Some(n), Some(pid), Some(rest)) = (parts.next(), parts.next(), parts.next()) else {
            return false;
        };
        let Some((entry, tag)) = rest.rsplit_once('.') else {
            return false;
        };
        matches!(tag, "staging" | "tmp" | "old")
            && pid.parse::<u32>().is_ok()
            && n.parse::<usize>().is_ok()
            && matches(entry)
    }
}

/// A staging folder for the output folder `target`.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    overwrite: bool,
    /// What `target` is, to tell whether an earlier output there may be replaced.
    kind: &'static OutputKind,
    published: bool,
}

impl StagedDir {
    /// Checks `target` (absent, empty, or — with `overwrite` — an earlier output of `kind`)
    /// and creates the staging folder `.<name>.staging-<pid>-<n>` beside it. A non-empty
    /// folder without the marker, or with anything vehpose does not write there, is never
    /// replaced, so a wrong path cannot delete unrelated files.
    pub fn create(target: &Path, overwrite: bool, kind: &'static OutputKind) -> Result<Self> {
        if target.exists() && !target.is_dir() {
            return Err(Error::io(
                target,
                io::Error::new(io::ErrorKind::AlreadyExists, "exists and is not a folder"),
            ));
        }
        check_replaceable(target, overwrite, kind)?;
        let parent = parent_of(target);
        std::fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        remove_stale_siblings(target);
        let staging = hidden_sibling(target, "staging")?;
        std::fs::create_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
        Ok(Self {
            target: target.to_path_buf(),
            staging,
            overwrite,
            kind,
            published: false,
        })
    }

    /// The folder to write into.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The final folder.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Renames the staging folder to the target. With `overwrite`, an existing output is
    /// first renamed aside, then removed once the new one is in place.
    pub fn publish(mut self) -> Result<()> {
        let dir = &self.target;
        let mut old = None;
        if dir.exists() {
            if check_replaceable(dir, self.overwrite, self.kind)? {
                let aside = hidden_sibling(dir, "old")?;
                std::fs::rename(dir, &aside).map_err(|e| Error::io(dir, e))?;
                old = Some(aside);
            } else {
                std::fs::remove_dir(dir).map_err(|e| Error::io(dir, e))?;
            }
        }
        if let Err(e) = std::fs::rename(&self.staging, dir) {
            if let Some(aside) = &old {
                let _ = std::fs::rename(aside, dir);
            }
            return Err(Error::io(dir, e));
        }
        self.published = true;
        if let Ok(p) = File::open(parent_of(dir)) {
            let _ = p.sync_all();
        }
        if let Some(aside) = old
            && let Err(e) = std::fs::remove_dir_all(&aside)
        {
            tracing::warn!(
                "could not remove the replaced output {}: {e}",
                aside.display()
            );
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.published {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

fn hidden_sibling(dir: &Path, tag: &str) -> Result<PathBuf> {
    let name = dir.file_name().ok_or_else(|| {
        Error::Invalid(format!("{}: not a folder name to write to", dir.display()))
    })?;
    let n = STAGING_COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(parent_of(dir).join(format!(
        ".{}.{tag}-{}-{n}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Whether process `pid` is alive; `None` where this cannot be told (no `/proc`).
fn process_alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    proc.join("self")
        .exists()
        .then(|| proc.join(pid.to_string()).exists())
}

/// Removes the hidden staging folders and temporary files of `target`
/// (`.<name>.staging-<pid>-<n>`, `.<name>.tmp-<pid>-<n>`, as [`hidden_sibling`] names
/// them) that a process killed before it could clean up left behind: only those whose
/// process is no longer alive, and only where that can be told (Linux's `/proc`). A
/// set-aside earlier output (`.<name>.old-…`) is kept: if the process died between the two
/// renames of [`StagedDir::publish`], it is the only copy. Failures are logged, not
/// returned: the new output does not depend on them.
fn remove_stale_siblings(target: &Path) {
    let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(parent_of(target)) else {
        return;
    };
    let prefix = format!(".{name}.");
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix) else {
            continue;
        };
        // `<tag>-<pid>-<n>` with a tag of ours.
        let mut parts = rest.rsplitn(3, '-');
        let (Some(n), Some(pid), Some(tag)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        let ours = matches!(tag, "staging" | "tmp");
        let (Ok(pid), true) = (pid.parse::<u32>(), n.parse::<usize>().is_ok()) else {
            continue;
        };
        if !ours || pid == std::process::id() || process_alive(pid) != Some(false) {
            continue;
        }
        let path = entry.path();
        let removed = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match removed {
            Ok(()) => tracing::info!("removed {} left by a process that died", path.display()),
            Err(e) => tracing::warn!("could not remove {}: {e}", path.display()),
        }
    }
}

fn parent_of(dir: &Path) -> PathBuf {
    match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Whether `dir` exists and holds anything (an error if it is not a folder).
fn non_empty_dir(dir: &Path) -> Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(mut it) => Ok(it.next().is_some()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(Error::io(dir, e)),
    }
}

/// Whether `dir` is an existing output to replace (`Ok(false)`: absent or empty): an error
/// unless `overwrite`, and unless it holds `kind`'s marker and only what vehpose writes.
fn check_replaceable(dir: &Path, overwrite: bool, kind: &OutputKind) -> Result<bool> {
    if !non_empty_dir(dir)? {
        return Ok(false);
    }
    if !overwrite {
        return Err(Error::io(
            dir,
            io::Error::new(
                io::ErrorKind::AlreadyExists,
                "folder exists and is not empty (pass --overwrite to replace it)",
            ),
        ));
    }
    let refuse = |why: String| {
        Err(Error::io(
            dir,
            io::Error::new(io::ErrorKind::AlreadyExists, why),
        ))
    };
    if !dir.join(kind.marker).is_file() {
        return refuse(format!(
            "folder is not empty and is not a vehpose {} (no {}): not replaced even with \
             overwrite",
            kind.name, kind.marker
        ));
    }
    let mut foreign = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !kind.owns(&name) {
            foreign.push(name);
        }
    }
    if !foreign.is_empty() {
        foreign.sort();
        let n = foreign.len();
        let shown = foreign.into_iter().take(5).collect::<Vec<_>>().join(", ");
        return refuse(format!(
            "holds {n} entr{} that vehpose does not write in a {} ({shown}{}): not replaced \
             even with overwrite, so that they are not deleted; move them out or choose \
             another output folder",
            if n == 1 { "y" } else { "ies" },
            kind.name,
            if n > 5 { ", …" } else { "" }
        ));
    }
    Ok(true)
}

/// Writes `bytes` to `path` through a hidden temporary file beside it and one rename, so
/// readers see the old file or the new one, never a half-written one.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let tmp = hidden_sibling(path, "tmp")?;
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEST_KIND: OutputKind = OutputKind {
        name: "test output",
        marker: "marker.json",
        entries: &["marker.json", "part", "eval-*.json"],
    };

    /// `--overwrite` replaces an earlier output only while it holds nothing but what
    /// vehpose writes there; a user's file beside it makes it irreplaceable, and stays.
    #[test]
    fn overwrite_replaces_only_folders_of_vehpose_files() {
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("out");
        let write = |staged: &StagedDir, name: &str| {
            std::fs::write(staged.path().join(name), name).unwrap();
        };
        let staged = StagedDir::create(&target, false, &TEST_KIND).unwrap();
        write(&staged, "marker.json");
        write(&staged, "eval-test.json");
        staged.publish().unwrap();
        // Our own files (and a killed process's temporary file) are replaced.
        std::fs::write(target.join(".eval-test.json.tmp-99999999-2"), "half").unwrap();
        let staged = StagedDir::create(&target, true, &TEST_KIND).unwrap();
        write(&staged, "marker.json");
        staged.publish().unwrap();
        assert!(!target.join("eval-test.json").exists());
        // A user's notes beside them are not.
        std::fs::write(target.join("notes.txt"), "mine").unwrap();
        let err = StagedDir::create(&target, true, &TEST_KIND).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("notes.txt") && msg.contains("not replaced"),
            "{msg}"
        );
        assert_eq!(
            std::fs::read_to_string(target.join("notes.txt")).unwrap(),
            "mine"
        );
        assert!(target.join("marker.json").is_file());
    }

    #[test]
    fn kinds_own_their_entries_and_leftovers_only() {
        for own in [
            "marker.json",
            "part",
            "eval-val.json",
            ".part.staging-12-0",
            ".eval-x.json.tmp-3-4",
            ".part.old-5-6",
        ] {
            assert!(TEST_KIND.owns(own), "{own}");
        }
        for foreign in [
            "notes.txt",
            "eval-val.md",
            ".part",
            ".notes.txt.tmp-3-4",
            ".part.backup-1-2",
            ".part.staging-x-0",
            ".DS_Store",
        ] {
            assert!(!TEST_KIND.owns(foreign), "{foreign}");
        }
    }

    /// A staging folder of a dead process is removed when the same output is staged again;
    /// a live process's, another output's and a set-aside earlier output are kept.
    #[test]
    fn stale_staging_of_dead_processes_is_removed() {
        if process_alive(1).is_none() {
            eprintln!("skipped: no /proc to tell dead processes from live ones");
            return;
        }
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("out");
        // Linux pids are below 2^22: this one is not running.
        let dead = tmp.path().join(".out.staging-99999999-0");
        let dead_tmp = tmp.path().join(".out.tmp-99999999-3");
        let live = tmp
            .path()
            .join(format!(".out.staging-{}-77", std::process::id()));
        let other = tmp.path().join(".other.staging-99999999-0");
        let aside = tmp.path().join(".out.old-99999999-1");
        for d in [&dead, &live, &other, &aside] {
            std::fs::create_dir_all(d.join("part")).unwrap();
        }
        std::fs::write(&dead_tmp, b"half").unwrap();
        let staged = StagedDir::create(&target, false, &TEST_KIND).unwrap();
        assert!(
            !dead.exists() && !dead_tmp.exists(),
            "the dead process's files stay"
        );
        assert!(live.exists() && other.exists() && aside.exists());
        drop(staged);
    }
}

/// A file written through a hidden sibling (`.<name>.tmp-<pid>-<n>`) and renamed onto its
/// path by [`commit`](Self::commit), for outputs too large to hold in memory (a stream's
/// JSON lines); dropped without `commit`, the sibling is removed, so a failed command never
/// leaves a half-written file.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<File>>,
}

impl AtomicFile {
    /// Starts the file that will be `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let tmp = hidden_sibling(path, "tmp")?;
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// Appends `bytes`.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        use std::io::Write;
        let f = self.file.as_mut().expect("not committed");
        f.write_all(bytes).map_err(|e| Error::io(&self.path, e))
    }

    /// Flushes, syncs and renames the file onto its path.
    pub fn commit(mut self) -> Result<()> {
        use std::io::Write;
        let mut f = self.file.take().expect("committed once");
        let result = (|| {
            f.flush()?;
            f.get_ref().sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        result.map_err(|e| {
            let _ = std::fs::remove_file(&self.tmp);
            Error::io(&self.path, e)
        })
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
