//! All or nothing in an output folder: a bake's files are written into a staging folder
//! beside `OUT` (same parent, so the same file system and renames that cannot half-happen)
//! and moved in only once every one of them is complete.
//!
//! The rule for what `OUT` holds afterwards: exactly the new set, plus every file that is
//! not ours. "Ours" are the files the new set names and those the earlier bake's
//! `manifest.json` lists under `files` (plain names only); an earlier map the new bake no
//! longer writes goes too, so old and new maps never mix under one manifest. Anything else
//! in `OUT` (notes, other tools' files, folders) is left alone.
//!
//! The swap moves our old files into a second sibling folder, the new ones in (the manifest
//! last), then deletes the old ones. A failure on the way puts everything back, so `OUT` is
//! byte-for-byte as it was. Only a kill that cannot be caught (SIGKILL, power loss) in the
//! middle of those renames can leave a mixture; the old files are then in the
//! `.<OUT>.bundlebake-old-<pid>` folder beside `OUT`.
//!
//! A [`Staging`] that is dropped without [`Staging::commit`] (an error, an interrupt)
//! removes its folder.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _, Result};

/// The manifest of a bake in `OUT`, whose `files` say which files an earlier bake wrote.
const MANIFEST: &str = "manifest.json";

/// The folder a set of output files is written into before it replaces those in `out`.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    /// Names written so far, in order (the manifest is expected last).
    names: Vec<String>,
}

/// `<parent>/.<name of out>.bundlebake-<what>-<pid>`: hidden, beside `out`, one per process.
fn sibling(out: &Path, what: &str) -> Result<PathBuf> {
    let name = out
        .file_name()
        .with_context(|| format!("output folder '{}' has no name", out.display()))?;
    let parent = out.parent().unwrap_or(Path::new(""));
    let mut sibling = std::ffi::OsString::from(".");
    sibling.push(name);
    sibling.push(format!(".bundlebake-{what}-{}", std::process::id()));
    Ok(parent.join(sibling))
}

/// Whether `name` is one plain file name (what a manifest may list: no folders, no `..`).
fn is_plain_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(std::path::Component::Normal(_)), None)
    ) && !name.contains(['/', '\\'])
}

impl Staging {
    /// Creates the staging folder beside `out` (and `out`'s parent folders, not `out`).
    pub fn new(out: &Path) -> Result<Self> {
        // `a/b/.` and `a/b/` name folder `b`; a bare `.` is the current folder by its name.
        let out = std::path::absolute(out)
            .with_context(|| format!("output folder '{}'", out.display()))?;
        let out: PathBuf = out.components().collect();
        if out.exists() && !out.is_dir() {
            bail!("output '{}' exists and is not a folder", out.display());
        }
        let dir = sibling(&out, "staging")?;
        if let Some(parent) = dir.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating folder '{}'", parent.display()))?;
        }
        let _ = std::fs::remove_dir_all(&dir); // a crashed run of a process with our pid
        std::fs::create_dir(&dir)
            .with_context(|| format!("creating staging folder '{}'", dir.display()))?;
        Ok(Self {
            out,
            dir,
            names: Vec::new(),
        })
    }

    /// The staging folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes file `name` of the set: `write` gets its path in the staging folder. Two
    /// files whose names differ only in case are refused (they would be one file on macOS
    /// and Windows).
    pub fn write(&mut self, name: &str, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        if !is_plain_name(name) {
            bail!("output file name '{name}' is not a plain file name");
        }
        let lower = name.to_ascii_lowercase();
        if let Some(other) = self.names.iter().find(|n| n.to_ascii_lowercase() == lower) {
            bail!("two output files would be named '{other}' and '{name}' (the same file where case is ignored)");
        }
        write(&self.dir.join(name))?;
        self.names.push(name.to_string());
        Ok(())
    }

    /// Moves the written set into `out`, replacing our earlier files (see the module
    /// header); `out` is created if it does not exist. On error `out` is as it was.
    pub fn commit(self) -> Result<()> {
        if !self.out.exists() {
            // Nothing to keep: one rename puts the whole set in place.
            return std::fs::rename(&self.dir, &self.out).with_context(|| {
                format!(
                    "renaming '{}' to '{}'",
                    self.dir.display(),
                    self.out.display()
                )
            });
        }
        let old = self.our_old_files();
        let backup = sibling(&self.out, "old")?;
        let _ = std::fs::remove_dir_all(&backup);
        std::fs::create_dir(&backup)
            .with_context(|| format!("creating folder '{}'", backup.display()))?;
        let mut swap = Swap::default();
        let result = swap.run(&self, &old, &backup);
        if result.is_err() {
            swap.undo(&self, &backup);
        }
        let _ = std::fs::remove_dir_all(&backup);
        result
    }

    /// Files in `out` that the earlier manifest lists or the new set replaces.
    fn our_old_files(&self) -> Vec<String> {
        let mut names: BTreeSet<String> = self.names.iter().cloned().collect();
        let manifest = std::fs::read(self.out.join(MANIFEST))
            .ok()
            .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok());
        if let Some(files) = manifest.as_ref().and_then(|m| m["files"].as_array()) {
            names.extend(files.iter().filter_map(|f| f.as_str()).map(String::from));
        }
        names
            .into_iter()
            .filter(|n| is_plain_name(n))
            .filter(|n| std::fs::symlink_metadata(self.out.join(n)).is_ok_and(|m| !m.is_dir()))
            .collect()
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        // After a commit the folder is gone (renamed to `out`) or empty.
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The renames done so far, to undo on failure.
#[derive(Default)]
struct Swap {
    moved_out: Vec<String>,
    moved_in: Vec<String>,
}

impl Swap {
    fn run(&mut self, staging: &Staging, old: &[String], backup: &Path) -> Result<()> {
        for name in old {
            rename(&staging.out.join(name), &backup.join(name))?;
            self.moved_out.push(name.clone());
        }
        for name in &staging.names {
            rename(&staging.dir.join(name), &staging.out.join(name))?;
            self.moved_in.push(name.clone());
        }
        Ok(())
    }

    /// Best effort: takes the new files out again and puts the old ones back.
    fn undo(&self, staging: &Staging, backup: &Path) {
        for name in &self.moved_in {
            let _ = std::fs::remove_file(staging.out.join(name));
        }
        for name in &self.moved_out {
            if let Err(e) = std::fs::rename(backup.join(name), staging.out.join(name)) {
                eprintln!(
                    "error: could not put '{}' back into '{}': {e}",
                    name,
                    staging.out.display()
                );
            }
        }
    }
}

fn rename(from: &Path, to: &Path) -> Result<()> {
    std::fs::rename(from, to)
        .with_context(|| format!("renaming '{}' to '{}'", from.display(), to.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap())
            .filter(|e| e.file_type().unwrap().is_file())
            .map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                (name, std::fs::read(e.path()).unwrap())
            })
            .collect();
        v.sort();
        v
    }

    fn put(dir: &Path, name: &str, text: &str) {
        std::fs::write(dir.join(name), text).unwrap();
    }

    fn old_bake(out: &Path) {
        std::fs::create_dir_all(out).unwrap();
        put(out, "old.exr", "old map");
        put(out, "a.exr", "old a");
        put(out, "notes.txt", "not ours");
        put(
            out,
            "manifest.json",
            r#"{"files": ["old.exr", "a.exr", "manifest.json", "../escape"]}"#,
        );
    }

    fn new_set(out: &Path, names: &[&str]) -> Staging {
        let mut staging = Staging::new(out).unwrap();
        for name in names {
            staging
                .write(name, |p| Ok(std::fs::write(p, format!("new {name}"))?))
                .unwrap();
        }
        staging
    }

    fn siblings(root: &Path) -> Vec<String> {
        let mut v: Vec<_> = std::fs::read_dir(root)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn commit_leaves_the_new_set_and_files_not_ours() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        old_bake(&out);
        put(root.path(), "escape", "outside OUT");
        new_set(&out, &["a.exr", "b.exr", "manifest.json"])
            .commit()
            .unwrap();
        let names: Vec<String> = files(&out).into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["a.exr", "b.exr", "manifest.json", "notes.txt"]);
        assert_eq!(std::fs::read(out.join("a.exr")).unwrap(), b"new a.exr");
        assert!(
            root.path().join("escape").exists(),
            "a '..' entry was followed"
        );
        assert_eq!(siblings(root.path()), ["escape", "out"]);
    }

    #[test]
    fn a_failed_swap_puts_everything_back() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        old_bake(&out);
        // A folder where a new file should go makes its rename fail after others moved.
        std::fs::create_dir(out.join("b.png")).unwrap();
        put(&out.join("b.png"), "inner", "x");
        let before = files(&out);
        let err = new_set(&out, &["a.exr", "b.exr", "b.png", "manifest.json"])
            .commit()
            .unwrap_err();
        assert!(format!("{err:#}").contains("b.png"), "{err:#}");
        assert_eq!(files(&out), before);
        assert_eq!(siblings(root.path()), ["out"]);
    }

    #[test]
    fn dropping_unfinished_staging_changes_nothing() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        drop(new_set(&out, &["a.exr"]));
        assert_eq!(siblings(root.path()), Vec::<String>::new());
        new_set(&out, &["a.exr"]).commit().unwrap();
        assert_eq!(files(&out).len(), 1);
        assert_eq!(siblings(root.path()), ["out"]);
    }

    #[test]
    fn names_that_differ_only_in_case_are_refused() {
        let root = tempfile::tempdir().unwrap();
        let mut staging = new_set(&root.path().join("out"), &["Floor.exr"]);
        let err = staging.write("floor.exr", |_| Ok(())).unwrap_err();
        assert!(err.to_string().contains("Floor.exr"), "{err}");
        assert!(staging.write("../x", |_| Ok(())).is_err());
    }
}
