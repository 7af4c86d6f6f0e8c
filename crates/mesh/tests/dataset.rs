//! The whole pipeline over the developer meshes (../shared/data/meshes, or $TSSR_DATA_DIR):
//! every mesh loads, round-trips through the tokenizer exactly, samples, and measures against
//! itself as exact. Skips with a visible message where the folder is absent (as in a user's clone).

use std::path::PathBuf;

use rayon::prelude::*;
use tssr_mesh::metrics::{compute, MetricOptions};
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::tokenizer::{detokenize, tokenize, DecodeOptions, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::topology::topology;

fn data_dir() -> PathBuf {
    std::env::var_os("TSSR_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/meshes")))
}

#[test]
fn every_developer_mesh_goes_through_the_pipeline() {
    let dir = data_dir();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        eprintln!("SKIPPED: {} not found (set TSSR_DATA_DIR to a folder of meshes to run this test)", dir.display());
        return;
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| tssr_mesh::io::Format::from_path(p).is_ok())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} holds no meshes", dir.display());

    let failures: Vec<String> = files
        .par_iter()
        .enumerate()
        .filter_map(|(i, f)| {
            let check = || -> Result<(), String> {
                let mesh = tssr_mesh::io::read_mesh(f).map_err(|e| e.to_string())?;
                mesh.validate(None).map_err(|e| e.to_string())?;
                for bins in [128, 1024] {
                    let vocab = Vocab::new(bins).unwrap();
                    let t = tokenize(&mesh, &TokenizerOptions { vocab, up: UpAxis::Y, normalize: true })
                        .map_err(|e| e.to_string())?;
                    if t.tokens.is_empty() {
                        return Err(format!("V={bins}: no faces survive tokenization"));
                    }
                    let d = detokenize(t.tokens.as_slice(), vocab, &DecodeOptions::exact());
                    let again = tokenize(&d, &TokenizerOptions { vocab, up: UpAxis::Z, normalize: false })
                        .map_err(|e| e.to_string())?;
                    if again.tokens != t.tokens {
                        return Err(format!("V={bins}: detokenize → tokenize is not the identity"));
                    }
                    let groups = t.tokens.shared_vertex_groups();
                    if groups.iter().flatten().any(|&o| o % 3 != 0 || o as usize >= t.tokens.len()) {
                        return Err("bad shared-vertex group offsets".into());
                    }
                }
                let cloud = sample_points(&mesh, 2048, i as u64).map_err(|e| e.to_string())?;
                if cloud.len() != 2048 || !cloud.has_normals() {
                    return Err("sampling gave the wrong count or no normals".into());
                }
                let m = compute(&mesh, &mesh, &MetricOptions { points: 4000, seed: i as u64, ..Default::default() })
                    .map_err(|e| e.to_string())?;
                if !(m.hd < 1e-6 && m.cd_l1 < 1e-6 && m.f1 == 1.0 && (m.nc - 1.0).abs() < 1e-6) {
                    return Err(format!("self-metrics are not exact: {m:?}"));
                }
                let topo = topology(&mesh);
                if topo.faces != mesh.num_faces() || topo.components == 0 {
                    return Err(format!("topology report is wrong: {topo:?}"));
                }
                Ok(())
            };
            check().err().map(|e| format!("{}: {e}", f.display()))
        })
        .collect();
    eprintln!("{} meshes checked, {} failed", files.len(), failures.len());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
