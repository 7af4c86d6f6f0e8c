//! The network f(x, t, c, flag) → (logits ∈ R^{S×V}, confidence ∈ R^S) of method.md §3: token
//! embedding, an hourglass over token → vertex → face levels and back, the logit head and the
//! detached classifier head φ.

use candle_core::{Device, Module, Tensor};
use candle_nn::{Embedding, VarBuilder};

use crate::config::Config;
use crate::error::{ModelError, Result};
use crate::nn::block::{Memory, Side, Stack};
use crate::nn::context::{Context, Task};
use crate::nn::layers::Linear;
use crate::nn::rope::{Level, RopeTable};
use crate::tssr::signals::PositionSignals;
use tssr_kernels::attention::Window;
use tssr_mesh::tokenizer::{Vocab, TOKENS_PER_FACE};

/// Shortening factor between levels.
const SHORTEN: usize = 3;

/// Outputs of one pass.
pub struct Output {
    /// `[B, S, V]`.
    pub logits: Tensor,
    /// φ logits `[B, S]` (pre-sigmoid), when asked for.
    pub confidence: Option<Tensor>,
}

/// Per-level masks and rotary tables for one sequence length (built once per batch shape).
pub struct LevelInputs {
    /// Rotary tables of the token, vertex and face levels.
    pub ropes: [RopeTable; 3],
    /// `[B, S_level]` u8 key-padding masks (1 = real), or `None` without padding.
    pub masks: [Option<Tensor>; 3],
    /// Position-signal features `[B or 1, S, F]` when the config has them ([`crate::tssr::signals`]).
    pub signals: Option<Tensor>,
}

impl LevelInputs {
    /// `valid`: `[B, S]` u8 (1 = real token) or `None`.
    pub fn new(cfg: &Config, s: usize, valid: Option<&Tensor>, device: &Device) -> Result<LevelInputs> {
        let table = |level: Level, len| RopeTable::for_level(cfg, level, len, device);
        let ropes = [table(Level::Token, s)?, table(Level::Vertex, s / 3)?, table(Level::Face, s / TOKENS_PER_FACE)?];
        let masks = match valid {
            None => [None, None, None],
            Some(v) => {
                // A face is real iff its first token is (padding comes in whole faces).
                let (b, _) = v.dims2()?;
                let vertex = v.reshape((b, s / 3, 3))?.narrow(2, 0, 1)?.squeeze(2)?.contiguous()?;
                let face =
                    v.reshape((b, s / TOKENS_PER_FACE, TOKENS_PER_FACE))?.narrow(2, 0, 1)?.squeeze(2)?.contiguous()?;
                [Some(v.clone()), Some(vertex), Some(face)]
            }
        };
        let signals = if cfg.position_signals {
            // N per item: its real faces (every face when nothing is padded).
            let faces: Vec<usize> = match &masks[2] {
                None => vec![s / TOKENS_PER_FACE],
                Some(f) => f
                    .to_dtype(candle_core::DType::U32)?
                    .sum(1)?
                    .to_vec1::<u32>()?
                    .into_iter()
                    .map(|n| n as usize)
                    .collect(),
            };
            Some(crate::tssr::signals::features(s, &faces, device)?)
        } else {
            None
        };
        Ok(LevelInputs { ropes, masks, signals })
    }

    fn side(&self, level: usize) -> Side<'_> {
        Side { rope: Some(&self.ropes[level]), mask: self.masks[level].as_ref() }
    }
}

/// The TSSR denoiser.
pub struct TssrNet {
    cfg: Config,
    embed: Embedding,
    tok_down: Stack,
    down1: Linear,
    vert_down: Stack,
    down2: Linear,
    face: Stack,
    up2: Linear,
    vert_up: Stack,
    up1: Linear,
    tok_up: Stack,
    head: Linear,
    classifier: [Linear; 3],
    signals: Option<PositionSignals>,
    /// The context modules: point encoder, time and flag embeddings.
    pub context: Context,
}

impl TssrNet {
    /// The denoiser a TSSR config describes, its weights from `vb`.
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<TssrNet> {
        cfg.validate()?;
        if !cfg.arch.is_tssr() {
            return Err(ModelError::Config("this config builds the AR baseline, not TSSR".into()));
        }
        let d = cfg.d_model;
        let n = cfg.stack_sizes();
        let first: Vec<usize> = n.iter().scan(0, |acc, &k| Some(std::mem::replace(acc, *acc + k))).collect();
        let stack = |i: usize, name: &str| Stack::new(cfg, n[i], first[i], vb.pp(name));
        Ok(TssrNet {
            cfg: cfg.clone(),
            embed: candle_nn::embedding(Vocab::new(cfg.bins)?.size() as usize, d, vb.pp("embed"))?,
            tok_down: stack(0, "tok_down")?,
            down1: Linear::new(SHORTEN * d, d, vb.pp("down1"))?,
            vert_down: stack(1, "vert_down")?,
            down2: Linear::new(SHORTEN * d, d, vb.pp("down2"))?,
            face: stack(2, "face")?,
            up2: Linear::new(d, SHORTEN * d, vb.pp("up2"))?,
            vert_up: stack(3, "vert_up")?,
            up1: Linear::new(d, SHORTEN * d, vb.pp("up1"))?,
            tok_up: stack(4, "tok_up")?,
            head: Linear::new(d, cfg.bins as usize, vb.pp("head"))?,
            classifier: [
                Linear::new(d, d / 2, vb.pp("classifier.0"))?,
                Linear::new(d / 2, d / 4, vb.pp("classifier.1"))?,
                Linear::new(d / 4, 1, vb.pp("classifier.2"))?,
            ],
            signals: match cfg.position_signals {
                true => Some(PositionSignals::new(cfg, vb.pp("signals"))?),
                false => None,
            },
            context: Context::new(cfg, vb.pp("context"))?,
        })
    }

    /// The config it was built from.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The device its weights are on.
    pub fn device(&self) -> &Device {
        self.embed.embeddings().device()
    }

    /// The local window of a level (as `q_per_face`/`k_per_face` positions), `None` = full attention.
    fn window(&self, faces: Option<usize>, q_per_face: usize, k_per_face: usize) -> Option<Window> {
        faces.map(|faces| Window::new(faces, q_per_face, k_per_face))
    }

    /// One pass. x `[B, S]` u32 ids (S a multiple of 9), `levels` from [`LevelInputs::new`],
    /// `context` from [`Context::tokens`] `[B, L + 2, d_ctx]`.
    pub fn forward(&self, x: &Tensor, levels: &LevelInputs, context: &Tensor, want_confidence: bool) -> Result<Output> {
        let (b, s) = x.dims2()?;
        if s == 0 || s % TOKENS_PER_FACE != 0 {
            return Err(ModelError::Input(format!("a sequence must be a non-zero multiple of 9 tokens, got {s}")));
        }
        if b == 0 {
            return Err(ModelError::Input("empty batch".into()));
        }
        let (cb, _, cd) = context.dims3()?;
        if cb != b || cd != self.cfg.ctx_dim {
            return Err(ModelError::Input(format!(
                "context is [{cb}, _, {cd}], expected [{b}, _, {}] for a batch of {b}",
                self.cfg.ctx_dim
            )));
        }
        if levels.ropes[0].len() != s {
            return Err(ModelError::Input(format!("level inputs are for {} tokens, x has {s}", levels.ropes[0].len())));
        }
        let d = self.cfg.d_model;
        let w = self.cfg.windows;
        let (t, v, f) = (levels.side(0), levels.side(1), levels.side(2));

        let e = self.embed.forward(x)?; // [B, S, d]
        let e = match (&self.signals, &levels.signals) {
            (Some(p), Some(feats)) => e.broadcast_add(&p.forward(feats)?)?,
            (None, _) => e,
            (Some(_), None) => return Err(ModelError::Input("level inputs built without position signals".into())),
        };
        // Token level, down: attends to the token embeddings.
        let h0 = self.tok_down.forward(
            &e,
            t,
            self.window(w.token, TOKENS_PER_FACE, TOKENS_PER_FACE),
            &Memory::new(Some((&e, t)), self.window(w.token, TOKENS_PER_FACE, TOKENS_PER_FACE), context),
        )?;
        // Down to the vertex level: concatenate each group of 3, Linear(3d → d).
        let xv = self.down1.forward(&h0.reshape((b, s / 3, SHORTEN * d))?)?; // [B, S/3, d]
        let h1 = self.vert_down.forward(
            &xv,
            v,
            self.window(w.vertex, 3, 3),
            &Memory::new(Some((&h0, t)), self.window(w.vertex, 3, TOKENS_PER_FACE), context),
        )?;
        // Down to the face level.
        let xf = self.down2.forward(&h1.reshape((b, s / 9, SHORTEN * d))?)?; // [B, S/9, d]
        let h2 = self.face.forward(
            &xf,
            f,
            self.window(w.face, 1, 1),
            &Memory::new(Some((&h1, v)), self.window(w.face, 1, 3), context),
        )?;
        // Up to the vertex level: Linear(d → 3d), split into 3 positions, plus the saved residual.
        let uv = (self.up2.forward(&h2)?.reshape((b, s / 3, d))? + &h1)?; // [B, S/3, d]
        let g1 = self.vert_up.forward(
            &uv,
            v,
            self.window(w.vertex, 3, 3),
            &Memory::new(Some((&h2, f)), self.window(w.vertex, 3, 1), context),
        )?;
        // Up to the token level.
        let ut = (self.up1.forward(&g1)?.reshape((b, s, d))? + &h0)?; // [B, S, d]
        let hf = self.tok_up.forward(
            &ut,
            t,
            self.window(w.token, TOKENS_PER_FACE, TOKENS_PER_FACE),
            &Memory::new(Some((&g1, v)), self.window(w.token, TOKENS_PER_FACE, 3), context),
        )?;

        let logits = self.head.forward(&hf)?; // [B, S, V]
        let confidence = if want_confidence {
            // φ on the detached hidden state: it trains only itself.
            let mut c = hf.detach();
            for (i, l) in self.classifier.iter().enumerate() {
                c = l.forward(&c)?;
                if i < 2 {
                    c = candle_nn::ops::silu(&c)?;
                }
            }
            Some(c.squeeze(2)?) // [B, S]
        } else {
            None
        };
        Ok(Output { logits, confidence })
    }

    /// Context tokens for a batch: encode the points, append time and flag tokens.
    pub fn context_tokens(&self, latents: &Tensor, t: &Tensor, task: Task) -> Result<Tensor> {
        self.context.tokens(latents, t, task)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, IndexOp};
    use candle_nn::{Optimizer, VarMap};

    fn micro() -> Config {
        Config::micro()
    }

    fn build(cfg: &Config) -> (VarMap, TssrNet) {
        let vm = VarMap::new();
        let net = TssrNet::new(cfg, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).unwrap();
        (vm, net)
    }

    fn ids(n_faces: usize, seed: u32, bins: u32) -> Vec<u32> {
        (0..9 * n_faces as u32).map(|i| (i * 7 + seed * 13) % bins).collect()
    }

    fn points(b: usize, p: usize) -> Tensor {
        let v: Vec<f32> = (0..b * p * 6).map(|i| ((i * 37 % 101) as f32 / 101.0) - 0.5).collect();
        Tensor::from_vec(v, (b, p, 6), &Device::Cpu).unwrap()
    }

    fn run(net: &TssrNet, x: &Tensor, valid: Option<&Tensor>, pts: &Tensor) -> Output {
        let (b, s) = x.dims2().unwrap();
        let lat = net.context.encoder.forward(pts).unwrap();
        let t = Tensor::full(0.5f32, b, &Device::Cpu).unwrap();
        let ctx = net.context_tokens(&lat, &t, Task::Refiner).unwrap();
        let levels = LevelInputs::new(net.config(), s, valid, &Device::Cpu).unwrap();
        net.forward(x, &levels, &ctx, true).unwrap()
    }

    #[test]
    fn output_shapes() {
        let cfg = micro();
        let (_, net) = build(&cfg);
        let x = Tensor::from_vec(ids(4, 0, cfg.bins), (1, 36), &Device::Cpu).unwrap();
        let out = run(&net, &x, None, &points(1, 16));
        assert_eq!(out.logits.dims(), &[1, 36, cfg.bins as usize]);
        assert_eq!(out.confidence.unwrap().dims(), &[1, 36]);
    }

    #[test]
    fn padding_does_not_change_real_outputs() {
        for windows in [micro().windows, crate::config::Windows::default()] {
            let cfg = Config { windows, ..micro() };
            let (_, net) = build(&cfg);
            let (n_a, n_b) = (3usize, 5usize);
            let pad = cfg.bins + 1;
            let a = ids(n_a, 1, cfg.bins);
            let b = ids(n_b, 2, cfg.bins);
            let pts = points(2, 16);
            // A alone, no padding.
            let xa = Tensor::from_vec(a.clone(), (1, 9 * n_a), &Device::Cpu).unwrap();
            let alone = run(&net, &xa, None, &pts.i(0..1).unwrap());
            // A padded to 5 faces, batched with B.
            let mut both = a.clone();
            both.resize(9 * n_b, pad);
            both.extend_from_slice(&b);
            let x = Tensor::from_vec(both.clone(), (2, 9 * n_b), &Device::Cpu).unwrap();
            let valid: Vec<u8> = both.iter().map(|&t| (t != pad) as u8).collect();
            let valid = Tensor::from_vec(valid, (2, 9 * n_b), &Device::Cpu).unwrap();
            let batched = run(&net, &x, Some(&valid), &pts);
            let got = batched.logits.i((0, 0..9 * n_a)).unwrap();
            let want = alone.logits.i(0).unwrap();
            let diff = crate::test_util::max_abs_diff(&got, &want);
            assert!(diff < 1e-4, "windows {windows:?}: padding changed real logits by {diff}");
            let cg = batched.confidence.unwrap().i((0, 0..9 * n_a)).unwrap();
            let cw = alone.confidence.unwrap().i(0).unwrap();
            let diff = crate::test_util::max_abs_diff(&cg, &cw);
            assert!(diff < 1e-4, "padding changed φ by {diff}");
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cfg = micro();
        let (_, net) = build(&cfg);
        let lat = net.context.encoder.forward(&points(1, 16)).unwrap();
        let t = Tensor::full(0.5f32, 1, &Device::Cpu).unwrap();
        let ctx = net.context_tokens(&lat, &t, Task::Sculptor).unwrap();
        let x = Tensor::zeros((1, 10), DType::U32, &Device::Cpu).unwrap();
        let levels = LevelInputs::new(&cfg, 18, None, &Device::Cpu).unwrap();
        assert!(net.forward(&x, &levels, &ctx, false).err().unwrap().to_string().contains("multiple of 9"));
        let x = Tensor::zeros((0, 18), DType::U32, &Device::Cpu).unwrap();
        assert!(net.forward(&x, &levels, &ctx, false).is_err(), "empty batch");
        let x = Tensor::zeros((2, 18), DType::U32, &Device::Cpu).unwrap();
        assert!(net.forward(&x, &levels, &ctx, false).err().unwrap().to_string().contains("context"));
        assert!(net.context.encoder.forward(&Tensor::zeros((1, 16, 3), DType::F32, &Device::Cpu).unwrap()).is_err());
    }

    /// The sculptor's masked-token loss on one sequence falls well below its start.
    #[test]
    fn overfits_one_mesh() {
        let cfg = micro();
        let (vm, net) = build(&cfg);
        let mut opt =
            candle_nn::AdamW::new(vm.all_vars(), candle_nn::ParamsAdamW { lr: 3e-3, ..Default::default() }).unwrap();
        let n = 6;
        let gt = ids(n, 3, cfg.bins);
        let pts = points(1, 16);
        let target = Tensor::from_vec(gt.clone(), 9 * n, &Device::Cpu).unwrap();
        let mut first = None;
        let mut last = 0.0;
        for step in 0..150u32 {
            // Mask a fixed half of the tokens, alternating which half.
            let x: Vec<u32> = gt
                .iter()
                .enumerate()
                .map(|(i, &t)| if (i as u32 + step).is_multiple_of(2) { cfg.bins } else { t })
                .collect();
            let x = Tensor::from_vec(x, (1, 9 * n), &Device::Cpu).unwrap();
            let out = run(&net, &x, None, &pts);
            let loss = candle_nn::loss::cross_entropy(&out.logits.squeeze(0).unwrap(), &target).unwrap();
            opt.backward_step(&loss).unwrap();
            let l: f32 = loss.to_scalar().unwrap();
            first.get_or_insert(l);
            last = l;
        }
        let first = first.unwrap();
        assert!(last < 0.2 * first, "loss {first} → {last}");
    }
}
