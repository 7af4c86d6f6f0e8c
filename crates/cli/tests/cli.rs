//! The CLI contract: outputs, JSON keys, exit codes (0 ok, 1 runtime error, 2 usage error), clear
//! errors naming the file, and no output file written on failure.

mod common;

use std::path::{Path, PathBuf};

use common::{s, stderr, train_micro, tssr};

/// A closed tetrahedron as an OBJ file (y up).
fn tetra_obj(dir: &Path) -> PathBuf {
    let p = dir.join("tetra.obj");
    std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n").unwrap();
    p
}

#[test]
fn inspect_json_has_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    let o = tssr(&["inspect", s(&tetra_obj(dir.path())), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "faces",
        "vertices",
        "components",
        "boundary_edges",
        "non_manifold_edges",
        "degenerate_faces",
        "misoriented_edges",
        "watertight",
    ] {
        assert!(v.get(k).is_some(), "missing key {k}: {v}");
    }
    assert_eq!(v["faces"], 4);
    assert_eq!(v["watertight"], true);
}

#[test]
fn tokenize_detokenize_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t1 = d.join("t1.txt");
    let o = tssr(&["tokenize", s(&tetra_obj(d)), "--bins", "64", "--out", s(&t1)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&t1).unwrap();
    assert_eq!(text.lines().count(), 4);
    assert!(text.lines().all(|l| l.split_whitespace().count() == 9));

    let m = d.join("m.obj");
    assert!(tssr(&["detokenize", s(&t1), "--bins", "64", "--out", s(&m)]).status.success());
    let t2 = d.join("t2.txt");
    let o = tssr(&["tokenize", s(&m), "--bins", "64", "--up", "z", "--no-normalize", "--out", s(&t2)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(text, std::fs::read_to_string(&t2).unwrap());
}

#[test]
fn bad_inputs_fail_cleanly_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let nan = d.join("nan.obj");
    std::fs::write(&nan, "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let empty = d.join("empty.obj");
    std::fs::write(&empty, "").unwrap();
    let png = d.join("image.stl");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR").unwrap();
    let tetra = tetra_obj(d);
    let out = d.join("out.txt");
    let cases: Vec<(Vec<&str>, &Path)> = vec![
        (vec!["tokenize", s(&nan), "--bins", "64", "--out", s(&out)], &nan),
        (vec!["tokenize", s(&empty), "--bins", "64", "--out", s(&out)], &empty),
        (vec!["tokenize", s(&png), "--bins", "64", "--out", s(&out)], &png),
        (vec!["tokenize", s(&tetra), "--bins", "64", "--max-faces", "3", "--out", s(&out)], &tetra),
    ];
    for (args, culprit) in cases {
        let o = tssr(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(s(culprit)), "the error must name the file: {e}");
        assert!(!e.contains("panicked"), "{e}");
        assert!(!out.exists(), "{args:?} wrote an output");
    }
    let o = tssr(&["tokenize", s(&tetra), "--bins", "1", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1), "bad bin count: {}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(tssr(&["tokenize", "x.obj"]).status.code(), Some(2));
    assert_eq!(tssr(&["no-such-command"]).status.code(), Some(2));
    assert_eq!(tssr(&["sample", "x.obj", "--points", "many", "--out", "p.ply"]).status.code(), Some(2));
}

#[test]
fn metrics_of_identical_meshes_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let m = tetra_obj(dir.path());
    let o = tssr(&["metrics", s(&m), s(&m), "--points", "2000", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["hd"].as_f64().unwrap() < 1e-9 && v["cd_l1"].as_f64().unwrap() < 1e-9);
    assert_eq!(v["f1"], 1.0);
    assert!((v["nc"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!(v.get("cd_l2").is_some());
}

#[test]
fn sample_shapes_render() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let shapes = d.join("shapes");
    let o = tssr(&["shapes", "--count", "3", "--seed", "5", "--out", s(&shapes)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let objs: Vec<_> = std::fs::read_dir(&shapes)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    assert_eq!(objs.len(), 3);
    assert!(shapes.join("manifest.json").exists());

    let pts = d.join("p.ply");
    let o = tssr(&["sample", s(&objs[0]), "--points", "500", "--fps", "--out", s(&pts)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let png = d.join("r.png");
    let o = tssr(&["render", s(&objs[0]), "--points", s(&pts), "--wire", "--views", "2", "--out", s(&png)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
}

#[test]
fn matmul_bf16_trains_or_says_what_the_cpu_lacks() {
    assert_eq!(tssr(&["--matmul", "fp8", "info"]).status.code(), Some(2));
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = train_micro(dir.path(), &run, "2", &["--matmul", "bf16"]);
    if tssr_kernels::matmul::bf16_supported() {
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("bf16 matmuls"), "{}", stderr(&o));
        assert!(run.join("checkpoint.safetensors").exists());
    } else {
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("AVX512-BF16"), "{}", stderr(&o));
        assert!(!run.exists(), "nothing is written when the precision cannot run");
    }
}

#[test]
fn train_resume_generate_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = d.join("run");
    let o = train_micro(d, &run, "2", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ckpt = run.join("checkpoint.safetensors");
    for f in ["checkpoint.safetensors", "log.jsonl", "run.json", "loss.png"] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    // Resume continues from step 2; a settings flag with --resume is refused.
    let o = train_micro(d, &run, "3", &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("from step 2"), "{}", stderr(&o));
    let o = train_micro(d, &run, "4", &["--resume", "--lr", "0.1"]);
    assert_ne!(o.status.code(), Some(0), "settings flags conflict with --resume");

    // Generate from a mesh: exactly N faces before welding, the output and its extras written.
    let tetra = tetra_obj(d);
    let out = d.join("g.obj");
    let png = d.join("g.png");
    let steps = d.join("steps");
    let o = tssr(&[
        "generate",
        "--checkpoint",
        s(&ckpt),
        "--input",
        s(&tetra),
        "--faces",
        "6",
        "--steps",
        "3",
        "--candidates",
        "1",
        "--early-stop",
        "false",
        "--weld",
        "0",
        "--out",
        s(&out),
        "--render",
        s(&png),
        "--save-steps",
        s(&steps),
    ]);
    let e = stderr(&o);
    if o.status.success() {
        assert!(e.contains("6 faces generated in 3 steps"), "{e}");
        assert!(out.exists() && png.exists() && steps.is_dir());
    } else {
        // An untrained micro model may emit only degenerate faces: then it says so and writes nothing.
        assert!(e.contains("collapsed"), "{e}");
        assert!(!out.exists());
    }

    // A box turned 20° about its up axis, sampled square to its footprint (--turn): the log says
    // how far, and the saved steps are turned back with the mesh.
    let (c, sn) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
    let mut obj = String::new();
    for z in [0.0, 0.6] {
        for (x, y) in [(-1.0, -0.5), (1.0, -0.5), (1.0, 0.5), (-1.0, 0.5)] {
            obj += &format!("v {} {} {z}\n", c * x - sn * y, sn * x + c * y);
        }
    }
    obj += "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\n";
    obj += "f 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
    let turned = d.join("turned.obj");
    std::fs::write(&turned, obj).unwrap();
    let (out, steps) = (d.join("t.obj"), d.join("t-steps"));
    let o = tssr(&[
        "generate",
        "--checkpoint",
        s(&ckpt),
        "--input",
        s(&turned),
        "--up",
        "z",
        "--faces",
        "6",
        "--steps",
        "2",
        "--candidates",
        "1",
        "--early-stop",
        "false",
        "--turn",
        "footprint",
        "--out",
        s(&out),
        "--save-steps",
        s(&steps),
    ]);
    let e = stderr(&o);
    if o.status.success() {
        assert!(e.contains("sampled turned 20.0° about the up axis"), "{e}");
    } else {
        assert!(e.contains("collapsed"), "{e}");
    }
    let o = tssr(&["generate", "--input", s(&turned), "--faces", "6", "--turn", "sideways", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));

    // Eval on two held-out shapes writes the report.
    let rep = d.join("rep");
    let o = tssr(&[
        "eval",
        "--checkpoint",
        s(&ckpt),
        "--data",
        "procedural:2",
        "--steps",
        "2",
        "--metric-points",
        "500",
        "--out",
        s(&rep),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["report.md", "report.csv", "report.json", "index.html", "sheet.png"] {
        assert!(rep.join(f).exists(), "{f} missing");
    }
    let pngs =
        std::fs::read_dir(&rep).unwrap().filter(|e| e.as_ref().unwrap().path().extension() == Some("png".as_ref()));
    assert_eq!(pngs.count(), 3, "a PNG per case and the sheet");
    // The sheet: both cases side by side, three 240-pixel panels each (PNG's IHDR width).
    let sheet = std::fs::read(rep.join("sheet.png")).unwrap();
    assert_eq!(u32::from_be_bytes(sheet[16..20].try_into().unwrap()), 2 * 3 * 240);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(v["summary"]["meshes"], 2);
    // The CSV: a header and one row per mesh, every row as wide as the header.
    let table = std::fs::read_to_string(rep.join("report.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{table}");
    assert!(rows[0].contains(&"facing") && rows[0].contains(&"misoriented_edges"), "{table}");
    assert!(rows.iter().all(|r| r.len() == rows[0].len()), "{table}");
    // The page: sortable tables, a 3D scene per case (even an empty output has one).
    let page = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(page.contains("<table class=\"sortable\" id=\"mesh-table\""), "no mesh table");
    assert_eq!(page.matches("<script type=\"application/json\" class=\"scene\">").count(), 2);

    // The point-cloud swap diagnostic scores the run's own validation shapes, then swapped clouds.
    let o = tssr(&["validate", "--checkpoint", s(&ckpt), "--items", "2", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((&v["items"], &v["from_run"]), (&serde_json::json!(2), &serde_json::json!(true)));
    let acc = |k: &str| v[k]["masked_accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&acc("own_clouds")) && (0.0..=1.0).contains(&acc("swapped_clouds")));
    assert_ne!(v["own_clouds"]["mask_loss"], v["swapped_clouds"]["mask_loss"]);
    let o = tssr(&["validate", "--checkpoint", s(&ckpt), "--items", "1"]);
    assert!(!o.status.success() && stderr(&o).contains("--items must be at least 2"), "{}", stderr(&o));

    // The mean of a checkpoint with itself is that checkpoint's network: it validates to the digit.
    let avg = d.join("avg.safetensors");
    let o = tssr(&["average", s(&ckpt), s(&ckpt), "--out", s(&avg)]);
    assert!(o.status.success() && stderr(&o).contains("the mean of 2 checkpoints"), "{}", stderr(&o));
    let o = tssr(&["validate", "--checkpoint", s(&avg), "--items", "2", "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(w["own_clouds"], v["own_clouds"]);
    // Another run's shapes: --run-seed draws them from its seed (the micro run's is 0 here).
    let seed = v["seed"].as_u64().unwrap();
    let other = |run_seed: u64| {
        let o =
            tssr(&["validate", "--checkpoint", s(&avg), "--items", "2", "--json", "--run-seed", &run_seed.to_string()]);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    assert_eq!(other(seed)["own_clouds"], v["own_clouds"], "its own seed: the run's shapes");
    assert_ne!(other(seed + 1)["own_clouds"], v["own_clouds"], "another seed: other clouds and masks");
    assert_eq!(other(seed + 1)["seed"], seed + 1);
    let junk = d.join("junk.safetensors");
    std::fs::write(&junk, b"not a checkpoint at all").unwrap();
    let none = d.join("avg-none.safetensors");
    let o = tssr(&["average", s(&ckpt), s(&junk), "--out", s(&none)]);
    assert!(o.status.code() == Some(1) && stderr(&o).contains("junk.safetensors") && !none.exists(), "{}", stderr(&o));
    assert_eq!(tssr(&["average", s(&ckpt), "--out", s(&none)]).status.code(), Some(2), "one input is a usage error");

    // Refused requests: each a clear error, nothing written.
    let garbage = d.join("garbage.safetensors");
    std::fs::write(&garbage, b"not a checkpoint at all").unwrap();
    let nan = d.join("nan.xyz");
    std::fs::write(&nan, "0 0 0 0 0 1\nnan 1 0 0 0 1\n1 1 1 0 0 1\n").unwrap();
    let bare = d.join("bare.xyz");
    std::fs::write(&bare, "0 0 0\n1 0 0\n0 1 0\n0 0 1\n").unwrap();
    let refused = d.join("refused.obj");
    let missing = d.join("none.safetensors");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--checkpoint", s(&garbage), "--input", s(&tetra), "--faces", "5"], "garbage.safetensors"),
        (vec!["--checkpoint", s(&missing), "--input", s(&tetra), "--faces", "5"], "none.safetensors"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&nan), "--faces", "5"], "nan.xyz"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&bare), "--faces", "5"], "no normals"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&tetra), "--faces", "0"], "--faces"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&tetra), "--faces", "31"], "at most 30"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&tetra), "--faces", "5", "--temperature=-1"], "temperature"),
        (vec!["--checkpoint", s(&ckpt), "--input", s(&tetra), "--faces", "5", "--fit", "9"], "--fit"),
    ];
    for (args, needle) in cases {
        let mut full = vec!["generate", "--out", s(&refused)];
        full.extend_from_slice(&args);
        let o = tssr(&full);
        let e = stderr(&o);
        assert!(matches!(o.status.code(), Some(1) | Some(2)), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: the error must say {needle:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
        assert!(!refused.exists(), "{args:?} wrote an output");
    }
}

/// The AR baseline through the same commands: `train --model ar`, `generate`, `eval`; and a CUDA
/// device asked of a CPU build is a clear error that writes nothing.
#[test]
fn ar_baseline_trains_generates_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = d.join("ar");
    let o = train_micro(d, &run, "2", &["--model", "ar"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ckpt = run.join("checkpoint.safetensors");
    let info = tssr(&["info", "--checkpoint", s(&ckpt), "--json"]);
    assert!(info.status.success(), "{}", stderr(&info));
    assert!(String::from_utf8_lossy(&info.stdout).contains("\"ar\""), "the config says it is the AR baseline");
    let rep = d.join("rep");
    let o =
        tssr(&["eval", "--checkpoint", s(&ckpt), "--data", "procedural:2", "--metric-points", "500", "--out", s(&rep)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(rep.join("report.json")).unwrap()).unwrap();
    for row in v["rows"].as_array().unwrap() {
        assert!(row["faces_out"].as_u64().unwrap() <= row["faces_asked"].as_u64().unwrap(), "{row}");
    }
    let out = d.join("ar.obj");
    let o =
        tssr(&["generate", "--checkpoint", s(&ckpt), "--input", s(&tetra_obj(d)), "--faces", "5", "--out", s(&out)]);
    let e = stderr(&o);
    assert!(o.status.success() || e.contains("collapsed"), "{e}");
    // With the face grammar (the default) the AR decoder writes exactly the asked faces.
    assert!(!o.status.success() || e.contains(": 5 faces generated"), "{e}");
    if !cfg!(feature = "cuda") {
        let refused = d.join("cuda.obj");
        let o = tssr(&[
            "generate",
            "--device",
            "cuda",
            "--checkpoint",
            s(&ckpt),
            "--input",
            s(&tetra_obj(d)),
            "--faces",
            "5",
            "--out",
            s(&refused),
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("built without CUDA"), "{}", stderr(&o));
        assert!(!refused.exists());
        let o =
            tssr(&["generate", "--device", "tpu", "--input", s(&tetra_obj(d)), "--faces", "5", "--out", s(&refused)]);
        assert_eq!(o.status.code(), Some(2), "a bad --device is a usage error: {}", stderr(&o));
    }
}

/// The built-in model travels with the binary: a copy outside the source tree, run from another
/// directory, generates with it (issue 15 §0), and a released checkpoint folder is taken as
/// `--checkpoint` and imported (issue 14).
#[test]
fn a_copied_binary_carries_the_builtin_model() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("tssr");
    std::fs::copy(env!("CARGO_BIN_EXE_tssr"), &bin).unwrap();
    let input = tetra_obj(dir.path());
    let out = dir.path().join("out.obj");
    let o = std::process::Command::new(&bin)
        .current_dir(dir.path())
        .args(["generate", "--input", s(&input), "--faces", "8", "--steps", "2", "--out", s(&out)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.is_file());
    let info = std::process::Command::new(&bin).args(["info", "--config", "builtin"]).output().unwrap();
    assert!(String::from_utf8_lossy(&info.stdout).contains("tiny-v64"));
}

/// `tssr official replay` on the dev fixture and on copies of it that must fail: a recorded output
/// moved outside its tolerance, an output the replay cannot compute, the recorded draws missing.
#[test]
fn the_official_replay_writes_every_output_and_fails_outside_the_tolerances() {
    let fx = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev"));
    if !fx.is_dir() {
        eprintln!("SKIPPED: the official fixture is not at {} (../shared is absent)", fx.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let pred = dir.path().join("pred.safetensors");
    let o = tssr(&["official", "replay", s(fx), "--out", s(&pred)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("75 of 75 compared outputs within"), "{}", stderr(&o));
    // Same names, shapes and dtypes as the manifest's outputs, less the ones §8 leaves out.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fx.join("manifest.json")).unwrap()).unwrap();
    let bytes = std::fs::read(&pred).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut expected = 0;
    for (name, e) in manifest["tensors"].as_object().unwrap() {
        let left_out =
            name.contains("_inter_") || name.contains("_rope_") || name.ends_with("_gap") || name == "samp_h";
        if e["file"] != "outputs.safetensors" || left_out {
            assert!(st.tensor(name).is_err(), "{name} should not be written");
            continue;
        }
        expected += 1;
        let t = st.tensor(name).unwrap_or_else(|_| panic!("{name} missing from the prediction"));
        let shape: Vec<usize> = serde_json::from_value(e["shape"].clone()).unwrap();
        assert_eq!(t.shape(), shape, "{name}");
        let dtype = format!("{:?}", t.dtype()).to_lowercase();
        let want = e["dtype"].as_str().unwrap().replace("float", "f").replace("uint", "u").replace("int", "i");
        assert_eq!(dtype, want, "{name}");
    }
    assert_eq!(st.len(), expected);

    // A copy of the fixture with `outputs` (None: no outputs file) and `manifest` edited.
    let copy = |tag: &str, outputs: Option<Vec<u8>>, manifest: &serde_json::Value| -> PathBuf {
        let d = dir.path().join(tag);
        std::fs::create_dir(&d).unwrap();
        std::os::unix::fs::symlink(fx.join("official").canonicalize().unwrap(), d.join("official")).unwrap();
        std::fs::copy(fx.join("inputs.safetensors"), d.join("inputs.safetensors")).unwrap();
        std::fs::write(d.join("manifest.json"), manifest.to_string()).unwrap();
        if let Some(o) = outputs {
            std::fs::write(d.join("outputs.safetensors"), o).unwrap();
        }
        d
    };
    let outputs = std::fs::read(fx.join("outputs.safetensors")).unwrap();
    // One recorded logit moved by 2e-4 (twice the tolerance).
    let moved = {
        let st = safetensors::SafeTensors::deserialize(&outputs).unwrap();
        let mut owned: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> = st
            .tensors()
            .into_iter()
            .map(|(n, v)| (n.to_string(), v.dtype(), v.shape().to_vec(), v.data().to_vec()))
            .collect();
        let logits = owned.iter_mut().find(|t| t.0 == "seq1_flag0_logits").unwrap();
        let x = f32::from_le_bytes(logits.3[40..44].try_into().unwrap()) + 2e-4;
        logits.3[40..44].copy_from_slice(&x.to_le_bytes());
        let views: Vec<(String, safetensors::tensor::TensorView)> = owned
            .iter()
            .map(|(n, d, sh, b)| (n.clone(), safetensors::tensor::TensorView::new(*d, sh.clone(), b).unwrap()))
            .collect();
        safetensors::serialize(views, None).unwrap()
    };
    let d = copy("moved", Some(moved), &manifest);
    let o = tssr(&["official", "replay", s(&d), "--out", s(&d.join("p.safetensors"))]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("outside the tolerances: seq1_flag0_logits"), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let row = table.lines().find(|l| l.starts_with("| seq1_flag0_logits |")).unwrap_or_default();
    assert!(row.contains("≤ 1.0e-4") && row.ends_with("| 0 | 1 | FAIL |"), "{table}");
    // An output nobody knows how to compute.
    let mut m = manifest.clone();
    m["tensors"]["mystery_state"] =
        serde_json::json!({"file": "outputs.safetensors", "shape": [1], "dtype": "float32"});
    let d = copy("unknown", Some(outputs.clone()), &m);
    let o = tssr(&["official", "replay", s(&d), "--out", s(&d.join("p.safetensors"))]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cannot compute: mystery_state"), "{}", stderr(&o));
    // No outputs file: the recorded draws kept there cannot be had; nothing is written.
    let d = copy("bare", None, &manifest);
    let p = d.join("p.safetensors");
    let o = tssr(&["official", "replay", s(&d), "--out", s(&p)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("enc_eps is kept in outputs.safetensors, which is absent"), "{}", stderr(&o));
    assert!(!p.exists());
}

#[test]
fn the_released_folder_is_a_checkpoint_and_imports() {
    let folder = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev/official"));
    if !folder.is_dir() {
        eprintln!("SKIPPED: the official fixture is not at {} (../shared is absent)", folder.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let input = tetra_obj(dir.path());
    let ckpt = dir.path().join("official.safetensors");
    let o = tssr(&["import", s(folder), "--out", s(&ckpt), "--rope", "released-eval"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tssr(&["info", "--checkpoint", s(&ckpt), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["config"]["wiring"]["rope_semantics"], "released-eval");
    for (checkpoint, method) in [(folder, "released"), (ckpt.as_path(), "hybrid")] {
        let out = dir.path().join(format!("{method}.obj"));
        let o = tssr(&[
            "generate",
            "--checkpoint",
            s(checkpoint),
            "--input",
            s(&input),
            "--faces",
            "6",
            "--method",
            method,
            "--steps",
            "3",
            // All three steps run: at the default σ the hybrid sampler may stop early (nothing unsure).
            "--early-stop",
            "false",
            "--candidates",
            "1",
            "--out",
            s(&out),
        ]);
        assert!(o.status.success(), "{method}: {}", stderr(&o));
        assert!(stderr(&o).contains("in 3 steps"), "{}", stderr(&o));
    }
    // Not a released folder: refused, naming what is missing, nothing written.
    let out = dir.path().join("never.obj");
    let o = tssr(&["generate", "--checkpoint", s(dir.path()), "--input", s(&input), "--faces", "6", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("meshtron_net/config.json"), "{}", stderr(&o));
    assert!(!out.exists());
    let o = tssr(&["import", s(dir.path()), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists());
}

/// `tssr inpaint` and `tssr generate --keep` with the built-in model: the kept faces come back as
/// the input had them (the same OBJ lines), the render is written; bad regions, face lists and
/// counts are refused with the counts or the file named, and nothing is written.
#[test]
fn inpaint_and_completion_keep_the_rest_and_refuse_bad_regions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = d.join("box.obj");
    // A unit cube (12 faces, y up), off the origin.
    std::fs::write(
        &input,
        "v 10 0 0\nv 11 0 0\nv 11 1 0\nv 10 1 0\nv 10 0 1\nv 11 0 1\nv 11 1 1\nv 10 1 1\n\
         f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n",
    )
    .unwrap();
    let out = d.join("out.obj");
    let png = d.join("out.png");
    let o = tssr(&[
        "inpaint",
        "--input",
        s(&input),
        "--region",
        "10.5,0.5,0.5,11.5,1.5,1.5",
        "--new-faces",
        "6",
        "--steps",
        "2",
        "--out",
        s(&out),
        "--render",
        s(&png),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("faces kept"), "{}", stderr(&o));
    assert!(png.is_file());
    // Vertex 7 (11, 1, 1) is the only corner in the box: the seven faces without it are kept, first,
    // with their corners where the input had them.
    let read = |p: &Path| {
        let m = tssr_mesh::read_mesh(p).unwrap();
        m.faces().iter().map(|f| f.map(|i| m.vertices()[i as usize])).collect::<Vec<_>>()
    };
    let kept: Vec<_> = read(&input).into_iter().filter(|f| !f.contains(&[11.0, 1.0, 1.0])).collect();
    assert_eq!(kept.len(), 7);
    assert_eq!(&read(&out)[..7], &kept[..]);

    let faces = d.join("faces.txt");
    std::fs::write(&faces, "0 1 # the bottom\n").unwrap();
    let listed = d.join("listed.obj");
    let o = tssr(&[
        "inpaint",
        "--input",
        s(&input),
        "--faces-from",
        s(&faces),
        "--new-faces",
        "2",
        "--steps",
        "2",
        "--out",
        s(&listed),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&read(&listed)[..10], &read(&input)[2..]);

    // Completion: the top half kept, the bottom half's surface as the scan.
    let top = d.join("top.obj");
    std::fs::write(&top, "v 10 1 0\nv 11 1 0\nv 11 1 1\nv 10 1 1\nf 1 4 3\nf 1 3 2\n").unwrap();
    let done = d.join("done.obj");
    let o = tssr(&[
        "generate",
        "--input",
        s(&input),
        "--keep",
        s(&top),
        "--faces",
        "10",
        "--steps",
        "2",
        "--out",
        s(&done),
        "--render",
        s(&d.join("done.png")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&read(&done)[..2], &read(&top)[..]);

    let refused = d.join("refused.obj");
    let missing = d.join("missing.txt");
    let cases: [(&[&str], &str); 5] = [
        (&["--region", "20,20,20,21,21,21", "--new-faces", "4"], "selects none of the mesh's 12 faces"),
        (&["--region", "0,-1,-1,20,2,2", "--new-faces", "4"], "selects all 12 faces"),
        (&["--region", "1,2,3", "--new-faces", "4"], "expected six numbers"),
        (&["--faces-from", s(&faces), "--new-faces", "0"], "--new-faces"),
        (&["--faces-from", s(&missing), "--new-faces", "3"], "missing.txt: cannot read"),
    ];
    for (args, why) in cases {
        let mut full = vec!["inpaint", "--input", s(&input), "--out", s(&refused)];
        full.extend_from_slice(args);
        let o = tssr(&full);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{args:?}: {}", stderr(&o));
        assert!(!refused.exists(), "{args:?} wrote a file");
    }
    std::fs::write(&faces, "3 12\n").unwrap();
    let o =
        tssr(&["inpaint", "--input", s(&input), "--faces-from", s(&faces), "--new-faces", "3", "--out", s(&refused)]);
    assert!(stderr(&o).contains("face index 12 is out of range: the mesh has 12 faces"), "{}", stderr(&o));
    let o = tssr(&["inpaint", "--input", s(&input), "--new-faces", "3", "--out", s(&refused)]);
    assert_eq!(o.status.code(), Some(2), "neither --region nor --faces-from: a usage error");
    assert!(!refused.exists());
}
