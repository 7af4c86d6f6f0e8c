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

#[test]
fn the_network_reproduces_the_official_logits_and_classifier() {
    let Some(f) = load(RopeSemantics::Rotation) else { return };
    for seq in ["seq0", "seq1"] {
        for (task, flag) in [(Task::Sculptor, 1), (Task::Refiner, 0)] {
            let (logits, acc, ctx) = forward(&f, seq, task);
            let key = format!("{seq}_flag{flag}");
            let dc = max_abs_diff(&ctx, f.get(&format!("{key}_context_full")));
            let dl = max_abs_diff(&logits, f.get(&format!("{key}_logits")));
            let da = max_abs_diff(&acc, &f.get(&format!("{key}_acc")).squeeze(2).unwrap());
            eprintln!("{key}: context {dc:.2e}, logits {dl:.2e}, acc {da:.2e}");
            assert!(dc <= 2e-5, "{key} context differs by {dc}");
            assert!(dl <= 1e-4, "{key} logits differ by {dl}");
            assert!(da <= 2e-5, "{key} acc differs by {da}");
        }
    }
}

#[test]
fn released_eval_semantics_reproduce_the_eval_cast() {
    let Some(f) = load(RopeSemantics::ReleasedEval) else { return };
    let (logits, acc, _) = forward(&f, "seq0", Task::Sculptor);
    let dl = max_abs_diff(&logits, f.get("seq0_flag1_logits_evalcast"));
    let da = max_abs_diff(&acc, &f.get("seq0_flag1_acc_evalcast").squeeze(2).unwrap());
    eprintln!("seq0_flag1 eval-cast: logits {dl:.2e}, acc {da:.2e}");
    assert!(dl <= 1e-4 && da <= 2e-5, "eval-cast logits {dl}, acc {da}");
    // And the two semantics really differ (the switch is not a no-op).
    let rot = f.get("seq0_flag1_logits");
    assert!(max_abs_diff(&logits, rot) > 1e-2);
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

/// The released sampler, teacher-forced through the recorded 200-step run (official-format.md §6.2):
/// step k's input is the recorded x_refine[k − 1] re-masked by the recorded draw; the sculptor's
/// argmax must equal the recorded x_sculpt[k], and the refiner's (fed the recorded x_sculpt[k]) the
/// recorded x_refine[k], wherever our top1 − top2 logit gap is at least 1e-3; the first three
/// steps' classifier and re-mask probabilities within 2e-5, and the schedule's numbers exactly.
#[test]
fn the_released_sampler_replays_the_official_run() {
    use tssr_model::tssr::released_sampler::{argmax_softmax, refine_and_classify, remask_scale, time_grid};
    let Some(f) = load(RopeSemantics::Rotation) else { return };
    let cfg = f.net.config().clone();
    let v = cfg.bins as usize;
    let mask = cfg.bins;
    let latents = f.get("samp_context").clone();
    let s = f.get("samp_full_x_refine").dim(1).unwrap();
    let levels = LevelInputs::new(&cfg, s, None, &Device::Cpu).unwrap();
    let mut pass = |x: &[u32], t: u32, task: Task, conf: bool| {
        let tt = Tensor::new(&[t as f32 / 1000.0], &Device::Cpu)?;
        let ctx = f.net.context_tokens(&latents, &tt, task)?;
        let o = f.net.forward(&Tensor::from_vec(x.to_vec(), (1, s), &Device::Cpu)?, &levels, &ctx, conf)?;
        let l: Vec<f32> = o.logits.flatten_all()?.to_vec1()?;
        let c = match o.confidence {
            Some(c) => Some(c.flatten_all()?.to_vec1()?),
            None => None,
        };
        Ok((l, c))
    };
    let grid = time_grid(200).unwrap();
    let want_grid: Vec<i64> = f.get("samp_time_idx").to_vec1().unwrap();
    assert_eq!(grid.iter().map(|&t| t as i64).collect::<Vec<_>>(), want_grid);
    let scale = remask_scale(200);
    let want_scale: Vec<f32> = f.get("samp_remask_scale").to_vec1().unwrap();
    let ds = scale.iter().zip(&want_scale).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(ds <= 1.2e-7, "remask scale differs by {ds} (torch's kernel may differ by 1 ulp)");

    let rows = |name: &str| -> Vec<Vec<u32>> { f.ids(name).to_vec2().unwrap() };
    let (sculpt, refine, remask) = (rows("samp_full_x_sculpt"), rows("samp_full_x_refine"), rows("samp_full_remask"));
    // Decisions whose gap is below 1e-3 are float noise (the manifest counts 2–5 under 1e-4).
    let gaps = |l: &[f32]| -> Vec<f32> {
        l.chunks_exact(v)
            .map(|r| {
                let mut s = r.to_vec();
                s.sort_by(|a, b| b.total_cmp(a));
                s[0] - s[1]
            })
            .collect()
    };
    let (mut checked, mut mismatched, mut close) = (0, 0, 0);
    for k in 0..200 {
        let x: Vec<u32> = if k == 0 {
            vec![mask; s]
        } else {
            refine[k - 1].iter().zip(&remask[k - 1]).map(|(&z, &r)| if r == 1 { mask } else { z }).collect()
        };
        let (ls, _) = pass(&x, grid[k], Task::Sculptor, false).unwrap();
        let (lr, _) = pass(&sculpt[k], grid[k], Task::Refiner, false).unwrap();
        for (ours, want, l) in [(argmax_softmax(&ls, v), &sculpt[k], &ls), (argmax_softmax(&lr, v), &refine[k], &lr)] {
            for ((a, b), g) in ours.iter().zip(want).zip(gaps(l)) {
                if g >= 1e-3 {
                    checked += 1;
                    mismatched += (a != b) as usize;
                } else {
                    close += 1;
                }
            }
        }
        if k < 3 {
            let step = |n: &str| f.get(&format!("samp_s{k}_{n}")).flatten_all().unwrap();
            let (z, acc, m) = refine_and_classify(&mut pass, &sculpt[k], grid[k], scale[k], v).unwrap();
            assert_eq!(z, refine[k]);
            let da = acc
                .iter()
                .zip(step("acc_prob").to_vec1::<f32>().unwrap())
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            let dm = m
                .iter()
                .zip(step("mask_prob").to_vec1::<f32>().unwrap())
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            eprintln!("step {k}: acc_prob {da:.1e}, mask_prob {dm:.1e}");
            assert!(da <= 2e-5 && dm <= 2e-5, "step {k}: acc {da}, mask {dm}");
        }
    }
    eprintln!("teacher-forced argmax: {mismatched} of {checked} differ ({close} with gap < 1e-3 not compared)");
    assert_eq!(mismatched, 0);
    assert!(checked >= 2 * 200 * s * 99 / 100);
    // The output is the last x_refine.
    let last: Vec<u32> = f.ids("samp_full_final").flatten_all().unwrap().to_vec1().unwrap();
    assert_eq!(last, refine[199]);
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

/// The point encoder inside the loaded model (the released names mapped under `context.`): the
/// recorded points give the recorded contexts, the posterior mean and the sampled one.
#[test]
fn the_model_encodes_the_recorded_points_as_the_official_code() {
    use tssr_model::nn::michelangelo::Posterior;
    let Some(f) = load(RopeSemantics::Rotation) else { return };
    let enc = &f.net.context.encoder;
    let points = f.get("enc_points");
    let mean = enc.latents(points, Posterior::Mean).unwrap();
    let sampled = enc.latents(points, Posterior::Sample(f.get("enc_eps"))).unwrap();
    let (dm, ds) =
        (max_abs_diff(&mean, f.get("enc_context_mean")), max_abs_diff(&sampled, f.get("enc_context_sampled")));
    eprintln!("encoder context: mean {dm:.1e}, sampled {ds:.1e}");
    assert!(dm <= 2e-5 && ds <= 2e-5, "{dm} {ds}");
    assert_eq!(enc.posterior_shape(), Some((16, 8)));
}
