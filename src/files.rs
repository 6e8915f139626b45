//! Output files written whole or not at all: each is written to a temporary file beside
//! it and renamed over it on success, so a failed write (a full disk, an error halfway)
//! leaves no partial file; and no output may be one of the command's inputs. An output
//! path that is a symbolic link is written through (the file it points at is replaced,
//! the link stays); one that is not a regular file (a pipe, `/dev/null`, a terminal)
//! is written straight into, never replaced; a directory is refused.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The temporary file beside `path` that [`Atomic`] writes first.
pub fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or("output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// Where an output named `path` goes ([`target`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// A regular file, new or to be replaced whole (through any symbolic links).
    Replace(PathBuf),
    /// Something that is not a regular file (a pipe, a device): written into as it is.
    Direct(PathBuf),
}

/// Where the output `path` goes: through its symbolic links to the file they name, and
/// into (not over) a pipe or a device. A directory is an error naming the path.
pub fn target(path: &Path) -> Result<Target> {
    let mut at = path.to_path_buf();
    // Follow the links one at a time (a dangling one names the file to create); a loop
    // is the operating system's error, named.
    for _ in 0..40 {
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&at)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                at = match at.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            Ok(m) if m.is_dir() => {
                anyhow::bail!("cannot write {}: it is a directory", path.display())
            }
            Ok(m) if m.is_file() => return Ok(Target::Replace(at)),
            Ok(_) => return Ok(Target::Direct(at)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Target::Replace(at)),
            Err(e) => {
                return Err(e).with_context(|| format!("cannot write {}", path.display()));
            }
        }
    }
    anyhow::bail!(
        "cannot write {}: too many levels of symbolic links",
        path.display()
    )
}

/// A file being written: [`Atomic::commit`] renames it into place; dropped without a
/// commit (an error on the way), it is removed.
pub struct Atomic {
    /// The path as given, for errors.
    path: PathBuf,
    /// The file the temporary replaces, or `None` when written straight into
    /// ([`Target::Direct`]).
    replace: Option<PathBuf>,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl Atomic {
    /// Start writing `path` (its directory is created; see [`target`]).
    pub fn create(path: &Path) -> Result<Self> {
        let cannot = || format!("cannot write {}", path.display());
        let (replace, tmp, file) = match target(path)? {
            Target::Direct(to) => {
                let file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&to)
                    .with_context(cannot)?;
                (None, to, file)
            }
            Target::Replace(to) => {
                if let Some(dir) = to.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("cannot create {}", dir.display()))?;
                }
                let tmp = temporary(&to);
                let file = std::fs::File::create(&tmp).with_context(cannot)?;
                (Some(to), tmp, file)
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            replace,
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// Flush and rename into place.
    pub fn commit(mut self) -> Result<()> {
        let path = self.path.clone();
        let file = self.file.take().expect("not yet committed");
        let file = file
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("cannot write {}", path.display()))?;
        let Some(to) = self.replace.clone() else {
            // A pipe or a device: flushed above; nothing to rename (and `sync_all` is
            // refused by some devices).
            return Ok(());
        };
        file.sync_all()
            .with_context(|| format!("cannot write {}", path.display()))?;
        drop(file);
        std::fs::rename(&self.tmp, &to)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(())
    }
}

impl Write for Atomic {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.as_mut().expect("not yet committed").write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().expect("not yet committed").flush()
    }
}

impl Drop for Atomic {
    fn drop(&mut self) {
        if self.file.take().is_some() && self.replace.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Write `bytes` to `path` whole or not at all; the error names the path.
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = Atomic::create(path)?;
    f.write_all(bytes)
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.commit()
}

/// Refuse an output that is one of the inputs (the same file by any path), before
/// anything is written.
pub fn refuse_inputs_as_outputs(inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    for o in outputs {
        if let Some(i) = inputs.iter().find(|i| same(i, o)) {
            anyhow::bail!(
                "{} is an input of this command ({}): refusing to overwrite it",
                o.display(),
                i.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_file_leaves_nothing_and_a_committed_one_is_whole() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        {
            let mut f = Atomic::create(&p).unwrap();
            f.write_all(b"half").unwrap();
        }
        assert!(!p.exists());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no temporary left"
        );
        write(&p, b"whole").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_link_is_written_through_and_a_device_into() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.json");
        std::fs::write(&real, "old").unwrap();
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink("real.json", &link).unwrap();
        write(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink(),
            "the link stays a link"
        );
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // A dangling link names the file to create.
        let dangling = dir.path().join("dangling.json");
        std::os::unix::fs::symlink("made.json", &dangling).unwrap();
        write(&dangling, b"made").unwrap();
        assert_eq!(
            std::fs::read(dir.path().join("made.json")).unwrap(),
            b"made"
        );
        // /dev/null is written into, and stays a device.
        assert_eq!(
            target(Path::new("/dev/null")).unwrap(),
            Target::Direct("/dev/null".into())
        );
        write(Path::new("/dev/null"), b"gone").unwrap();
        assert!(!std::fs::metadata("/dev/null").unwrap().is_file());
        // A full device is an error naming the path, and stays a device.
        if Path::new("/dev/full").exists() {
            let e = write(Path::new("/dev/full"), &[0; 1 << 16]).unwrap_err();
            assert!(format!("{e:#}").contains("cannot write /dev/full"), "{e:#}");
            assert!(!std::fs::metadata("/dev/full").unwrap().is_file());
        }
        // A directory is refused by name.
        let e = write(dir.path(), b"x").unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        // A loop of links is an error, not a hang.
        let a = dir.path().join("a");
        std::os::unix::fs::symlink("b", &a).unwrap();
        std::os::unix::fs::symlink("a", dir.path().join("b")).unwrap();
        assert!(write(&a, b"x").is_err());
    }

    #[test]
    fn an_input_is_never_an_output() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, "x").unwrap();
        let other = dir.path().join("./s.toml");
        assert!(refuse_inputs_as_outputs(&[&p], &[&other]).is_err());
        assert!(refuse_inputs_as_outputs(&[&p], &[&dir.path().join("r.json")]).is_ok());
    }
}
