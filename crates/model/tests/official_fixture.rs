//! The released network against the official code's recorded outputs (official-format.md §8): the
//! dev fixture's random-weight checkpoint in the released layout, run by the same network code as
//! tssr's own models under the released wiring. Skipped, visibly, where ../shared is absent.

use std::collections::HashMap;
use std::path::PathBuf;

use candle_core::{DType, Device, IndexOp, Tensor};
use candle_nn::VarBuilder;
use tssr_model::nn::context::Task;
use tssr_model::official;
use tssr_model::tssr::network::{LevelInputs, TssrNet};
use tssr_model::RopeSemantics;

fn fixture() -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/official-fixture/dev"));
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("SKIPPED: the official fixture is not at {} (../shared is absent)", dir.display());
        None
    }
}

struct Fixture {
    net: TssrNet,
    tensors: HashMap<String, Tensor>,
}

fn load(semantics: RopeSemantics) -> Option<Fixture> {
    let dir = fixture()?;
    let off = official::read(&dir.join("official"), semantics, &Device::Cpu).unwrap();
    let vb = VarBuilder::from_tensors(off.tensors.into_iter().collect(), DType::F32, &Device::Cpu);
    let net = TssrNet::new(&off.config, vb).unwrap();
    let mut tensors = candle_core::safetensors::load(dir.join("inputs.safetensors"), &Device::Cpu).unwrap();
    tensors.extend(candle_core::safetensors::load(dir.join("outputs.safetensors"), &Device::Cpu).unwrap());
    Some(Fixture { net, tensors })
}

impl Fixture {
    fn get(&self, name: &str) -> &Tensor {
        self.tensors.get(name).unwrap_or_else(|| panic!("fixture tensor {name} missing"))
    }
    fn ids(&self, name: &str) -> Tensor {
        self.get(name).to_dtype(DType::U32).unwrap()
    }
    /// The time input of a recorded integer step index: t = index / 1000.
    fn t(&self, name: &str) -> Tensor {
        (self.get(name).to_dtype(DType::F32).unwrap() / 1000.0).unwrap()
    }
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    let a = a.to_dtype(DType::F32).unwrap().flatten_all().unwrap();
    let b = b.to_dtype(DType::F32).unwrap().flatten_all().unwrap();
    assert_eq!(a.dims(), b.dims());
    (a - b).unwrap().abs().unwrap().max(0).unwrap().to_scalar().unwrap()
}

/// One recorded forward: (logits, acc) of `seq` with `flag` on the recorded context.
fn forward(f: &Fixture, seq: &str, task: Task) -> (Tensor, Tensor, Tensor) {
    let x = f.ids(&format!("{seq}_ids"));
    let s = x.dim(1).unwrap();
    let ctx = f.net.context_tokens(f.get("net_context"), &f.t(&format!("{seq}_t")), task).unwrap();
    let levels = LevelInputs::new(f.net.config(), s, None, &Device::Cpu).unwrap();
    let out = f.net.forward(&x, &levels, &ctx, true).unwrap();
    (out.logits, out.confidence.unwrap(), ctx)
}

/// `tssr official replay` on the dev fixture: every recorded output the replay is asked for
/// (official-format.md §8: all but `*_inter_*`, `*_rope_*`, `*_gap`, `samp_h`) is computed with the
/// manifest's name, shape and dtype, and is within §8's tolerances, with the sampler teacher-forced
/// (§6.2) and free-running from the recorded draws alike.
#[test]
fn the_replay_reproduces_every_official_output() {
    use std::collections::BTreeSet;
    use tssr_model::official::compare::compare;
    use tssr_model::official::fixture::Store;
    use tssr_model::official::replay::{is_excluded, replay, Forcing};
    let Some(dir) = fixture() else { return };
    let outputs = Store::open(&dir.join("outputs.safetensors")).unwrap();
    let recorded: BTreeSet<String> = outputs.names().into_iter().filter(|n| !is_excluded(n)).collect();
    for (forcing, used) in [(None, Forcing::Teacher), (Some(Forcing::Free), Forcing::Free)] {
        let r = replay(&dir, forcing).unwrap();
        assert!(r.unknown.is_empty(), "{:?}", r.unknown);
        assert_eq!(r.forcing, Some(used));
        let cmp = compare(&r, &outputs);
        assert_eq!(cmp.iter().map(|c| c.name.clone()).collect::<BTreeSet<_>>(), recorded);
        for c in &cmp {
            assert!(c.ok && c.problem.is_none(), "{used:?}: {c:?}");
        }
        // Near ties are the rare exception: under 0.1 % of the sampler's argmax decisions.
        let (ties, compared): (usize, usize) = cmp
            .iter()
            .filter(|c| c.name.starts_with("samp_full_x_"))
            .fold((0, 0), |a, c| (a.0 + c.near_ties, a.1 + c.compared));
        eprintln!(
            "{used:?}: {} outputs within tolerance; full run {compared} argmax compared, {ties} near ties",
            cmp.len()
        );
        assert!(compared >= 2 * 200 * 180 * 999 / 1000 && ties * 1000 < compared, "{ties} {compared}");
        let worst =
            |prefix: &str| cmp.iter().filter(|c| c.name.starts_with(prefix)).map(|c| c.max_abs).fold(0.0, f64::max);
        eprintln!("max |Δ|: logits {:.1e}, encoder {:.1e}", worst("seq"), worst("enc_"));
    }
    // The eval-cast semantics are a real switch: its logits are not the module's.
    let r = replay(&dir, None).unwrap();
    let (a, b) =
        (&r.tensors["seq0_flag1_logits"].values.to_f64(), &r.tensors["seq0_flag1_logits_evalcast"].values.to_f64());
    assert!(a.iter().zip(b.iter()).any(|(x, y)| (x - y).abs() > 1e-2));
}

#[test]
fn rope_tables_match_the_official_ones() {
    let Some(f) = load(RopeSemantics::Rotation) else { return };
    let cfg = f.net.config();
    let hd = cfg.head_dim();
    for (name, level, len) in [
        ("seq0_rope_token_table", tssr_model::nn::rope::Level::Token, 180),
        ("seq0_rope_face_table", tssr_model::nn::rope::Level::Face, 20),
    ] {
        // The released dispatch gives the face level the token table unless F = hd/2; the face table
        // itself is the 1-D one, which is what the per-level dispatch builds for the face level.
        let mut c = cfg.clone();
        c.wiring.rope_dispatch = tssr_model::RopeDispatch::PerLevel;
        let table = tssr_model::nn::rope::RopeTable::for_level(&c, level, len, &Device::Cpu).unwrap();
        let want = f.get(name); // [rows, hd/2, (re, im)]
        let cos = table.cos.narrow(1, 0, hd / 2).unwrap();
        let sin = table.sin.narrow(1, 0, hd / 2).unwrap();
        let (dc, ds) =
            (max_abs_diff(&cos, &want.i((.., .., 0)).unwrap()), max_abs_diff(&sin, &want.i((.., .., 1)).unwrap()));
        eprintln!("{name}: cos {dc:.1e}, sin {ds:.1e}");
        assert!(dc < 1e-4 && ds < 1e-4, "{name}: {dc} {ds}");
    }
}

/// A writable copy of the fixture's released folder, with `edit(name, tensor) → Some(replacement)`
/// applied to the network's tensors (`None` drops a tensor) and the network saved in `dtype`.
fn edited_copy(
    edit: impl Fn(&str, Tensor) -> Option<(String, Tensor)>,
    dtype: DType,
    shards: usize,
) -> Option<tempfile::TempDir> {
    let src = fixture()?.join("official");
    let dir = tempfile::tempdir().unwrap();
    for part in ["meshtron_net", "point_encoder", "tokenizer"] {
        std::fs::create_dir_all(dir.path().join(part)).unwrap();
        for e in std::fs::read_dir(src.join(part)).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), dir.path().join(part).join(e.file_name())).unwrap();
        }
    }
    let net = dir.path().join("meshtron_net");
    let weights = net.join("diffusion_pytorch_model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    // The complex RoPE tables (which candle cannot hold) are left out: the loader skips them anyway,
    // and the unedited fixture covers a folder that has them.
    let mut keep: Vec<(String, Tensor)> = Vec::new();
    for (name, view) in st.tensors() {
        if view.dtype() == safetensors::Dtype::C64 {
            continue;
        }
        let t = candle_core::safetensors::Load::load(&view, &Device::Cpu).unwrap();
        if let Some((n, t)) = edit(&name, t) {
            keep.push((n, t.to_dtype(dtype).unwrap()));
        }
    }
    std::fs::remove_file(&weights).unwrap();
    let chunk = keep.len().div_ceil(shards);
    let mut weight_map = serde_json::Map::new();
    for (i, part) in keep.chunks(chunk).enumerate() {
        let file = if shards == 1 {
            "diffusion_pytorch_model.safetensors".to_string()
        } else {
            format!("diffusion_pytorch_model-{:05}-of-{shards:05}.safetensors", i + 1)
        };
        for (n, _) in part {
            weight_map.insert(n.clone(), file.clone().into());
        }
        let part: HashMap<String, Tensor> = part.iter().cloned().collect();
        candle_core::safetensors::save(&part, net.join(&file)).unwrap();
    }
    if shards > 1 {
        let index = serde_json::json!({ "metadata": {}, "weight_map": weight_map });
        std::fs::write(net.join("diffusion_pytorch_model.safetensors.index.json"), index.to_string()).unwrap();
    }
    Some(dir)
}

fn read_err(dir: &std::path::Path) -> String {
    match official::read(dir, RopeSemantics::Rotation, &Device::Cpu) {
        Ok(_) => panic!("{} should be refused", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bf16_and_sharded_folders_load_to_the_same_network() {
    let Some(f) = load(RopeSemantics::Rotation) else { return };
    let (want, _, _) = forward(&f, "seq0", Task::Sculptor);
    // Sharded F32: the same numbers exactly.
    let dir = edited_copy(|n, t| Some((n.to_string(), t)), DType::F32, 3).unwrap();
    let off = official::read(dir.path(), RopeSemantics::Rotation, &Device::Cpu).unwrap();
    assert_eq!(off.stored_dtype, DType::F32);
    let net = TssrNet::new(
        &off.config,
        VarBuilder::from_tensors(off.tensors.into_iter().collect(), DType::F32, &Device::Cpu),
    )
    .unwrap();
    let g = Fixture { net, tensors: f.tensors.clone() };
    assert_eq!(max_abs_diff(&forward(&g, "seq0", Task::Sculptor).0, &want), 0.0, "sharded");
    // BF16 on disk (as the hidden fixture and probably the 2B release): widened exactly; the
    // logits move only by the weights' own rounding.
    let dir = edited_copy(|n, t| Some((n.to_string(), t)), DType::BF16, 1).unwrap();
    let off = official::read(dir.path(), RopeSemantics::Rotation, &Device::Cpu).unwrap();
    assert_eq!(off.stored_dtype, DType::BF16);
    let net = TssrNet::new(
        &off.config,
        VarBuilder::from_tensors(off.tensors.into_iter().collect(), DType::F32, &Device::Cpu),
    )
    .unwrap();
    let g = Fixture { net, tensors: f.tensors.clone() };
    let d = max_abs_diff(&forward(&g, "seq0", Task::Sculptor).0, &want);
    eprintln!("bf16 weights: logits within {d:.3} of the f32 ones");
    assert!(d > 0.0 && d < 1.0, "{d}");
}

#[test]
fn broken_folders_are_refused_naming_the_problem() {
    let Some(_) = fixture() else { return };
    let q = "hourglass_transformer.pre_transformer.layers.0.attn1.to_q.weight";
    let missing = edited_copy(|n, t| (n != q).then(|| (n.to_string(), t)), DType::F32, 1).unwrap();
    let e = read_err(missing.path());
    assert!(e.contains(&format!("missing meshtron_net/{q}")), "{e}");
    let misshaped =
        edited_copy(|n, t| Some((n.to_string(), if n == q { t.narrow(0, 0, 20).unwrap() } else { t })), DType::F32, 1)
            .unwrap();
    let e = read_err(misshaped.path());
    assert!(e.contains(q) && e.contains("[20, 40]"), "{e}");
    let extra = edited_copy(
        |n, t| Some((if n == "to_logits.bias" { "to_logits.bogus".to_string() } else { n.to_string() }, t)),
        DType::F32,
        1,
    )
    .unwrap();
    let e = read_err(extra.path());
    assert!(e.contains("unexpected tensor meshtron_net/to_logits.bogus"), "{e}");
    // An unknown config key, and a folder that is not a released checkpoint.
    let dir = edited_copy(|n, t| Some((n.to_string(), t)), DType::F32, 1).unwrap();
    let cfg = dir.path().join("meshtron_net/config.json");
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cfg).unwrap()).unwrap();
    json["no_such_key"] = 1.into();
    std::fs::write(&cfg, json.to_string()).unwrap();
    let e = read_err(dir.path());
    assert!(e.contains("no_such_key") && e.contains("meshtron_net/config.json"), "{e}");
    std::fs::remove_dir_all(dir.path().join("meshtron_net")).unwrap();
    let e = read_err(dir.path());
    assert!(e.contains("meshtron_net/config.json") && e.contains("missing"), "{e}");
    let e = read_err(&dir.path().join("tokenizer/tokenizer_config.json"));
    assert!(e.contains("not a folder"), "{e}");
}
