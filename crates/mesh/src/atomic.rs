//! Atomic file writes: write a temporary file beside the target (`.NAME.PID.tmp`), fsync it, rename
//! it over the target and fsync the directory, so a reader (or a crash, or a power cut) never sees a
//! half-written file. A writer killed before the rename leaves its temporary file behind;
//! [`remove_stale_temps`] clears those of dead processes.

use std::fs;
use std::io::{self, Write};
use std::path::Path;

/// Write `path` atomically with what `fill` writes into a buffered writer.
///
/// On any error the temporary file is removed and `path` is left as it was.
pub fn write_atomic<F>(path: &Path, fill: F) -> io::Result<()>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "no file name"))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let file = fs::File::create(&tmp)?;
        let mut w = io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        fs::rename(&tmp, path)?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Make a rename in `dir` durable (Unix: fsync the directory; elsewhere nothing to do).
fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    fs::File::open(dir)?.sync_all()?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// The writer's pid of a temporary file name of [`write_atomic`] (`.NAME.PID.tmp`).
fn temp_owner(file_name: &str) -> Option<u32> {
    let rest = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (_, pid) = rest.rsplit_once('.')?;
    pid.parse().ok()
}

/// Whether process `pid` is alive (Linux: `/proc/PID` exists; elsewhere every pid counts as alive,
/// so nothing is taken for stale).
pub fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Remove the temporary files of [`write_atomic`] in `dir` whose writer is dead (killed before its
/// rename); returns their paths. Files that are not ours (another name pattern) or whose writer
/// still runs are left alone.
pub fn remove_stale_temps(dir: &Path) -> io::Result<Vec<std::path::PathBuf>> {
    let mut removed = Vec::new();
    for entry in fs::read_dir(dir)? {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else { continue };
        if temp_owner(name).is_some_and(|pid| !process_alive(pid)) && path.is_file() {
            fs::remove_file(&path)?;
            removed.push(path);
        }
    }
    removed.sort();
    Ok(removed)
}

/// Write `bytes` to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_target_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        write_bytes_atomic(&p, b"old").unwrap();
        let err = write_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("boom"))
        });
        assert!(err.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "temporary file left behind");
    }

    #[test]
    fn stale_temps_of_dead_writers_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // A pid above the kernel's limit (2^22) is never alive.
        let dead = d.join(".checkpoint.safetensors.4194305.tmp");
        let mine = d.join(format!(".log.jsonl.{}.tmp", std::process::id()));
        let other = d.join(".notes.tmp");
        let target = d.join("checkpoint.safetensors");
        for p in [&dead, &mine, &other, &target] {
            fs::write(p, b"x").unwrap();
        }
        assert_eq!(remove_stale_temps(d).unwrap(), vec![dead.clone()]);
        assert!(!dead.exists() && mine.exists() && other.exists() && target.exists());
        assert_eq!(temp_owner(".a.b.12.tmp"), Some(12));
        assert_eq!(temp_owner("a.12.tmp"), None);
    }
}
