//! Every file of `tests/malformed/` must be refused by `read_mesh` with an error naming the file,
//! and never make it panic. `tests/malformed/EXPECTED.md` lists each file and what is wrong with it.

use std::collections::BTreeSet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use tssr_mesh::io::{parse_mesh, read_mesh, Format};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed")
}

fn corpus_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus())
        .expect("tests/malformed exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.file_name().is_some_and(|n| n != "EXPECTED.md"))
        .collect();
    files.sort();
    files
}

fn panic_message(e: &(dyn std::any::Any + Send)) -> String {
    e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
}

#[test]
fn every_malformed_file_is_refused_cleanly() {
    let files = corpus_files();
    assert!(files.len() >= 25, "the corpus has only {} files", files.len());
    let mut failures = Vec::new();
    for path in &files {
        match catch_unwind(|| read_mesh(path)) {
            Err(panic) => failures.push(format!("{}: PANICKED: {}", path.display(), panic_message(&*panic))),
            Ok(Ok(mesh)) => failures.push(format!(
                "{}: was read ({} vertices, {} faces) but should be refused",
                path.display(),
                mesh.num_vertices(),
                mesh.num_faces()
            )),
            Ok(Err(err)) => {
                let msg = err.to_string();
                println!("{msg}");
                if !msg.starts_with(&path.display().to_string()) {
                    failures.push(format!("{}: the error does not start with the path: {msg}", path.display()));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} files failed:\n{}", failures.len(), files.len(), failures.join("\n"));
}

#[test]
fn every_file_is_listed_in_expected_md() {
    let listed: BTreeSet<String> = std::fs::read_to_string(corpus().join("EXPECTED.md"))
        .expect("EXPECTED.md exists")
        .lines()
        .filter_map(|l| l.strip_prefix("| `")?.split('`').next().map(str::to_string))
        .collect();
    let present: BTreeSet<String> =
        corpus_files().iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(listed, present, "EXPECTED.md and the folder disagree");
}

/// Whatever the format a reader is told, no file of the corpus makes it panic.
#[test]
fn no_reader_panics_on_any_corpus_file() {
    let mut failures = Vec::new();
    for path in corpus_files() {
        let bytes = std::fs::read(&path).unwrap();
        for format in Format::ALL {
            if let Err(panic) = catch_unwind(AssertUnwindSafe(|| parse_mesh(&bytes, format, Some(&corpus())))) {
                failures.push(format!("{} as {format}: {}", path.display(), panic_message(&*panic)));
            }
        }
    }
    assert!(failures.is_empty(), "panics:\n{}", failures.join("\n"));
}
