//! `tssr official replay` (official-format.md §8): compute every output a fixture's manifest lists
//! from its `official/` checkpoint, `inputs.safetensors` and recorded draws, with the same names,
//! shapes and dtypes, by the same code `tssr generate` runs (the released wiring of tssr's network,
//! the Michelangelo encoder, the released sampler and tokenizer).
//!
//! Left out, as §8 says: the `*_inter_*` hidden states, the `*_rope_*` tables, the `*_gap` margins
//! and `samp_h`. What comes from torch's RNG is read, not computed: the posterior noise `enc_eps` and
//! the re-mask draws `samp_*_remask` (§6.2), from whichever file the manifest keeps them in.
//!
//! The sampler is replayed in one of two ways ([`Forcing`]): **teacher-forced** (§6.2's way: step k's
//! input is the recorded x_refine[k − 1] re-masked by the recorded draw, and the refiner gets the
//! recorded x_sculpt[k], so an argmax decided within float noise cannot send the rest of the run
//! elsewhere), or **free-running** (our own x_refine and x_sculpt carried on, with the recorded
//! draws). Teacher forcing needs the recorded trajectory (`samp_full_x_*`, `samp_s*_x_*`), kept
//! with the outputs; without it the replay runs free.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::rc::Rc;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use safetensors::Dtype;
use tssr_mesh::tokenizer::released::{ReleasedTokenizer, BOS_LEN, EOS_LEN};
use tssr_mesh::tokenizer::UpAxis;

use super::fixture::{Fixture, Values};
use crate::config::RopeSemantics;
use crate::error::{ModelError, Result};
use crate::nn::context::{Encoder, Task};
use crate::nn::michelangelo::{farthest_point_sampling, fps_count, Michelangelo, Posterior};
use crate::tssr::network::{LevelInputs, TssrNet};
use crate::tssr::released_sampler::{argmax_softmax, classify, remask_scale, time_grid, top_gap, Pass};

/// An argmax decided by a top-1 − top-2 logit gap under this is float noise: not compared (§8).
pub const NEAR_TIE: f32 = 1e-3;

/// How the recorded sampler runs are replayed (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Forcing {
    /// Each step from the recorded previous step (§6.2).
    Teacher,
    /// Our own steps carried on, with the recorded re-mask draws.
    Free,
}

/// One computed output.
#[derive(Clone, Debug)]
pub struct Predicted {
    /// Its shape (the manifest's).
    pub shape: Vec<usize>,
    /// Its dtype (the manifest's).
    pub dtype: Dtype,
    /// Its elements.
    pub values: Values,
    /// For argmax outputs and what follows from them: the elements our own logits decided within
    /// [`NEAR_TIE`] of a tie.
    pub near_tie: Option<Vec<bool>>,
}

/// What [`replay`] computed.
pub struct Replay {
    /// Every computed output, by manifest name.
    pub tensors: BTreeMap<String, Predicted>,
    /// Outputs the manifest lists that the replay does not know how to compute (a failure).
    pub unknown: Vec<String>,
    /// Outputs left out by §8's rule (`*_inter_*`, `*_rope_*`, `*_gap`, `samp_h`).
    pub excluded: Vec<String>,
    /// The recorded tensors read from the outputs file as inputs (draws, teacher trajectory).
    pub read_from_outputs: BTreeSet<String>,
    /// How the sampler was replayed, if the manifest lists sampler outputs.
    pub forcing: Option<Forcing>,
}

/// Whether §8 leaves output `name` out of the replay.
pub fn is_excluded(name: &str) -> bool {
    name.contains("_inter_") || name.contains("_rope_") || name.ends_with("_gap") || name == "samp_h"
}

/// Replay the fixture at `dir`; `forcing` `None` teacher-forces where the recorded trajectory is there.
pub fn replay(dir: &Path, forcing: Option<Forcing>) -> Result<Replay> {
    let fx = Fixture::open(dir)?;
    let wanted: Vec<String> =
        fx.manifest.iter().filter(|(n, e)| e.is_output() && !is_excluded(n)).map(|(n, _)| n.clone()).collect();
    let excluded =
        fx.manifest.iter().filter(|(n, e)| e.is_output() && is_excluded(n)).map(|(n, _)| n.clone()).collect();
    let mut r = Replayer::new(fx, wanted.iter().cloned().collect(), forcing);
    let mut out = Replay {
        tensors: BTreeMap::new(),
        unknown: Vec::new(),
        excluded,
        read_from_outputs: BTreeSet::new(),
        forcing: None,
    };
    for name in &wanted {
        match r.compute(name)? {
            Some((values, near_tie)) => {
                let entry = r.fx.entry(name).expect("listed");
                let n: usize = entry.shape.iter().product();
                if values.len() != n {
                    return Err(ModelError::Input(format!(
                        "{name}: computed {} elements, the manifest's shape {:?} holds {n}",
                        values.len(),
                        entry.shape
                    )));
                }
                values.to_bytes(entry.dtype, name)?; // fits the dtype
                let p = Predicted { shape: entry.shape.clone(), dtype: entry.dtype, values, near_tie };
                out.tensors.insert(name.clone(), p);
            }
            None => out.unknown.push(name.clone()),
        }
    }
    out.read_from_outputs = r.read_from_outputs;
    out.forcing = r.forcing_used;
    Ok(out)
}

impl Replay {
    /// Write the computed outputs to `path` as safetensors (atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(n, p)| Ok((n.clone(), p.dtype, p.shape.clone(), p.values.to_bytes(p.dtype, n)?)))
            .collect::<Result<_>>()?;
        let views = bytes
            .iter()
            .map(|(n, d, s, b)| {
                let v = safetensors::tensor::TensorView::new(*d, s.clone(), b)
                    .map_err(|e| ModelError::Input(format!("{n}: {e}")))?;
                Ok((n.clone(), v))
            })
            .collect::<Result<Vec<_>>>()?;
        let data = safetensors::serialize(views, None).map_err(|e| ModelError::Input(e.to_string()))?;
        tssr_mesh::atomic::write_bytes_atomic(path, &data)
            .map_err(|error| ModelError::Io { path: path.display().to_string(), error })
    }
}

type Out = (Values, Option<Vec<bool>>);

/// The state of one replay: the networks (built on first use), the outputs computed so far.
struct Replayer {
    fx: Fixture,
    wanted: BTreeSet<String>,
    forcing: Option<Forcing>,
    forcing_used: Option<Forcing>,
    nets: Option<(Rc<TssrNet>, Option<Rc<TssrNet>>)>,
    done: BTreeMap<String, Out>,
    groups: BTreeSet<String>,
    read_from_outputs: BTreeSet<String>,
}

fn f32s(t: &Tensor) -> Result<Values> {
    Ok(Values::F32(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?))
}

fn ints(v: &[u32]) -> Values {
    Values::Int(v.iter().map(|&x| x as i64).collect())
}

/// x ← K where `remask`, else `z` (§6.1 step 6).
fn remasked(z: &[u32], remask: &[i64], mask: u32) -> Vec<u32> {
    z.iter().zip(remask).map(|(&z, &r)| if r != 0 { mask } else { z }).collect()
}

impl Replayer {
    fn new(fx: Fixture, wanted: BTreeSet<String>, forcing: Option<Forcing>) -> Replayer {
        Replayer {
            fx,
            wanted,
            forcing,
            forcing_used: None,
            nets: None,
            done: BTreeMap::new(),
            groups: BTreeSet::new(),
            read_from_outputs: BTreeSet::new(),
        }
    }

    fn wants(&self, name: &str) -> bool {
        self.wanted.contains(name)
    }

    /// A recorded tensor (noting the ones read from the outputs file).
    fn recorded(&mut self, name: &str) -> Result<(Vec<usize>, Values)> {
        if self.fx.entry(name).is_some_and(|e| e.is_output()) {
            self.read_from_outputs.insert(name.to_string());
        }
        self.fx.recorded(name)
    }

    fn tensor(&mut self, name: &str) -> Result<Tensor> {
        let (shape, values) = self.recorded(name)?;
        Ok(match values {
            Values::F32(v) => Tensor::from_vec(v, shape, &Device::Cpu)?,
            Values::F64(v) => Tensor::from_vec(v, shape, &Device::Cpu)?.to_dtype(DType::F32)?,
            Values::Int(v) => Tensor::from_vec(v, shape, &Device::Cpu)?,
        })
    }

    fn ids(&mut self, name: &str) -> Result<Vec<u32>> {
        let (_, v) = self.recorded(name)?;
        Ok(v.ints(name)?.iter().map(|&x| x as u32).collect())
    }

    /// The network under the module's RoPE semantics, or the eval-cast one (§7).
    fn net(&mut self, evalcast: bool) -> Result<Rc<TssrNet>> {
        if self.nets.is_none() {
            let off = super::read(&self.fx.checkpoint(), RopeSemantics::Rotation, &Device::Cpu)?;
            let tensors: std::collections::HashMap<String, Tensor> = off.tensors.into_iter().collect();
            let eval = if self.wanted.iter().any(|n| n.ends_with("_evalcast")) {
                let mut cfg = off.config.clone();
                cfg.wiring.rope_semantics = RopeSemantics::ReleasedEval;
                let vb = VarBuilder::from_tensors(tensors.clone(), DType::F32, &Device::Cpu);
                Some(Rc::new(TssrNet::new(&cfg, vb)?))
            } else {
                None
            };
            let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
            self.nets = Some((Rc::new(TssrNet::new(&off.config, vb)?), eval));
        }
        let (net, eval) = self.nets.as_ref().expect("built");
        Ok(Rc::clone(if evalcast { eval.as_ref().expect("built when an _evalcast output is wanted") } else { net }))
    }

    fn put(&mut self, name: String, values: Values, near_tie: Option<Vec<bool>>) {
        self.done.insert(name, (values, near_tie));
    }

    fn compute(&mut self, name: &str) -> Result<Option<Out>> {
        if !self.done.contains_key(name) {
            self.compute_group(name)?;
        }
        Ok(self.done.remove(name))
    }

    fn compute_group(&mut self, name: &str) -> Result<()> {
        let group = if name.starts_with("enc_") {
            "enc".to_string()
        } else if name.starts_with("samp_") {
            "samp".to_string()
        } else if let Some((seq, flag, evalcast)) = parse_seq(name) {
            format!("{seq}_flag{flag}{}", if evalcast { "_evalcast" } else { "" })
        } else if let Some((prefix, group, _)) = parse_tok(name) {
            format!("{prefix}_{group}")
        } else {
            return Ok(());
        };
        if !self.groups.insert(group.clone()) {
            return Ok(()); // computed already: the name is not one the group makes
        }
        if group == "enc" {
            self.encoder()
        } else if group == "samp" {
            self.sampler()
        } else if let Some((seq, flag, evalcast)) = parse_seq(name) {
            self.forward(&seq, flag, evalcast)
        } else {
            let (prefix, group, _) = parse_tok(name).expect("parsed above");
            self.tokenizer(&prefix, &group)
        }
    }

    /// The `enc_*` outputs (§4).
    fn encoder(&mut self) -> Result<()> {
        let points = if self.fx.has_recorded("enc_points") {
            self.tensor("enc_points")?
        } else {
            let raw = self.tensor("enc_points_raw")?;
            let perm = self.tensor("enc_perm")?.to_dtype(DType::U32)?;
            raw.index_select(&perm, 1)?
        };
        if self.wants("enc_points") {
            self.put("enc_points".into(), f32s(&points)?, None);
        }
        let eps = if self.wants("enc_eps") || self.wants("enc_context_sampled") {
            Some(self.tensor("enc_eps")?)
        } else {
            None
        };
        let first = self.fx.entry("enc_fourier_first8").map(|e| e.shape[0]).unwrap_or(8);
        let enc: Michelangelo = match &self.net(false)?.context.encoder {
            Encoder::Michelangelo(m) => (**m).clone(),
            Encoder::Perceiver(_) => {
                return Err(ModelError::Input("the fixture's network has no Michelangelo encoder".into()))
            }
        };
        if self.wants("enc_fourier_first8") {
            let xyz = points.narrow(1, 0, first.min(points.dim(1)?))?.narrow(2, 0, 3)?;
            self.put("enc_fourier_first8".into(), f32s(&enc.fourier(&xyz)?)?, None);
        }
        if self.wants("enc_fps_idx") {
            // The FPS queries of `use_downsample` (§4.3 step 2), from point 0.
            let xyz: Vec<Vec<f32>> = points.narrow(2, 0, 3)?.squeeze(0)?.to_vec2()?;
            let xyz: Vec<[f32; 3]> = xyz.iter().map(|p| [p[0], p[1], p[2]]).collect();
            let idx = farthest_point_sampling(&xyz, fps_count(xyz.len(), enc.config().num_latents));
            self.put("enc_fps_idx".into(), Values::Int(idx.iter().map(|&i| i as i64).collect()), None);
        }
        let latents = enc.shape_latents(&points)?;
        let moments = enc.moments(&latents)?;
        self.put("enc_shape_latents".into(), f32s(&latents)?, None);
        self.put("enc_moments".into(), f32s(&moments)?, None);
        self.put("enc_context_mean".into(), f32s(&enc.decode(&enc.kl_embed(&moments, Posterior::Mean)?)?)?, None);
        if let Some(eps) = eps {
            let sampled = enc.decode(&enc.kl_embed(&moments, Posterior::Sample(&eps))?)?;
            self.put("enc_context_sampled".into(), f32s(&sampled)?, None);
            self.put("enc_eps".into(), f32s(&eps)?, None); // the recorded draw, as given
        }
        Ok(())
    }

    /// `seq{i}_flag{f}_{logits,acc,context_full}[_evalcast]` (§3): one forward of the recorded tokens.
    fn forward(&mut self, seq: &str, flag: u32, evalcast: bool) -> Result<()> {
        let task = match flag {
            1 => Task::Sculptor,
            0 => Task::Refiner,
            _ => return Err(ModelError::Input(format!("{seq}: flag {flag} is neither 1 (sculptor) nor 0 (refiner)"))),
        };
        let x = self.tensor(&format!("{seq}_ids"))?.to_dtype(DType::U32)?;
        let t = (self.tensor(&format!("{seq}_t"))?.to_dtype(DType::F32)? / 1000.0)?;
        let latents = self.tensor("net_context")?;
        let net = self.net(evalcast)?;
        let ctx = net.context_tokens(&latents, &t, task)?;
        let levels = LevelInputs::new(net.config(), x.dim(1)?, None, &Device::Cpu)?;
        let out = net.forward(&x, &levels, &ctx, true)?;
        let acc = out.confidence.expect("asked for φ");
        let sfx = if evalcast { "_evalcast" } else { "" };
        let key = format!("{seq}_flag{flag}");
        self.put(format!("{key}_logits{sfx}"), f32s(&out.logits)?, None);
        self.put(format!("{key}_acc{sfx}"), f32s(&acc)?, None);
        self.put(format!("{key}_context_full{sfx}"), f32s(&ctx)?, None);
        Ok(())
    }

    /// The `samp_*` outputs (§6): the schedule, the first recorded steps and the whole run.
    fn sampler(&mut self) -> Result<()> {
        let cfg = self.net(false)?.config().clone();
        let (v, mask) = (cfg.bins as usize, cfg.bins);
        let shape = |r: &Self, n: &str| r.fx.entry(n).map(|e| e.shape.clone());
        let steps = ["samp_full_remask", "samp_full_x_refine", "samp_full_x_sculpt", "samp_remask_scale", "samp_h"]
            .iter()
            .find_map(|n| shape(self, n).map(|s| s[0]))
            .unwrap_or(200);
        let grid = time_grid(steps)?;
        let scale = remask_scale(steps);
        self.put("samp_time_idx".into(), ints(&grid), None);
        self.put("samp_remask_scale".into(), Values::F32(scale.clone()), None);

        let step_ks: BTreeSet<usize> =
            self.wanted.iter().filter_map(|n| n.strip_prefix("samp_s")?.split_once('_')?.0.parse().ok()).collect();
        let wants_full = self.wanted.iter().any(|n| n.starts_with("samp_full_"));
        if step_ks.is_empty() && !wants_full {
            return Ok(());
        }
        // S = 9F: the length of the ground-truth ids without BOS and EOS (§6.1 step 2).
        let s = match self.fx.entry("samp_input_ids") {
            Some(e) => e.shape.last().copied().unwrap_or(0).saturating_sub(BOS_LEN + EOS_LEN),
            None => {
                shape(self, "samp_full_x_refine").or_else(|| shape(self, "samp_s0_x_in")).map(|s| s[1]).unwrap_or(0)
            }
        };
        if s == 0 || s % 9 != 0 {
            return Err(ModelError::Input(format!("the sampler's sequence length {s} is not 9 tokens per face")));
        }
        let latents = self.tensor("samp_context")?;
        let has = |r: &Self, n: &str| r.fx.has_recorded(n);
        let can_teach = (!wants_full || (has(self, "samp_full_x_refine") && has(self, "samp_full_x_sculpt")))
            && step_ks
                .iter()
                .all(|k| has(self, &format!("samp_s{k}_x_refine")) && has(self, &format!("samp_s{k}_x_sculpt")));
        let forcing = self.forcing.unwrap_or(if can_teach { Forcing::Teacher } else { Forcing::Free });
        self.forcing_used = Some(forcing);
        let teacher = forcing == Forcing::Teacher;
        let full_remask: Option<Vec<i64>> = if has(self, "samp_full_remask") {
            Some(self.recorded("samp_full_remask")?.1.ints("samp_full_remask")?.to_vec())
        } else {
            None
        };

        let net = self.net(false)?;
        let levels = LevelInputs::new(&cfg, s, None, &Device::Cpu)?;
        let mut pass = |x: &[u32], t: u32, task: Task, conf: bool| -> Result<(Vec<f32>, Option<Vec<f32>>)> {
            let tt = Tensor::new(&[t as f32 / 1000.0], &Device::Cpu)?;
            let ctx = net.context_tokens(&latents, &tt, task)?;
            let o = net.forward(&Tensor::from_vec(x.to_vec(), (1, s), &Device::Cpu)?, &levels, &ctx, conf)?;
            let c = match o.confidence {
                Some(c) => Some(c.flatten_all()?.to_vec1()?),
                None => None,
            };
            Ok((o.logits.flatten_all()?.to_vec1()?, c))
        };
        // One pass's argmax and the tokens it decided within NEAR_TIE of a tie.
        let argmax = |pass: &mut Pass<'_>, x: &[u32], t: u32, task: Task| -> Result<(Vec<u32>, Vec<bool>)> {
            let (l, _) = pass(x, t, task, false)?;
            Ok((argmax_softmax(&l, v), top_gap(&l, v).iter().map(|&g| g < NEAR_TIE).collect()))
        };
        let mut made: Vec<(String, Values, Option<Vec<bool>>)> = Vec::new();
        let mut recorded_ids = BTreeMap::<String, Vec<u32>>::new();
        let mut read = |r: &mut Self, n: &str| -> Result<Vec<u32>> {
            if !recorded_ids.contains_key(n) {
                let ids = r.ids(n)?;
                recorded_ids.insert(n.to_string(), ids);
            }
            Ok(recorded_ids[n].clone())
        };
        let row = |all: &[i64], k: usize| all[k * s..(k + 1) * s].to_vec();

        // The first steps as recorded one by one (samp_s{k}_*), from all-[MASK].
        if let Some(&last) = step_ks.iter().next_back() {
            let mut prev: Option<(Vec<u32>, Vec<bool>)> = None; // our x_refine of step k − 1
            for k in 0..=last {
                let draw = |r: &mut Self, k: usize| -> Result<Vec<i64>> {
                    let n = format!("samp_s{k}_remask");
                    match (&full_remask, r.fx.has_recorded(&n)) {
                        (_, true) => Ok(r.recorded(&n)?.1.ints(&n)?.to_vec()),
                        (Some(all), false) => Ok(row(all, k)),
                        (None, false) => Err(ModelError::Input(format!("{n}: the recorded re-mask draw is missing"))),
                    }
                };
                let (x_in, in_tie) = match &prev {
                    None => (vec![mask; s], vec![false; s]),
                    Some((ours, tie)) => {
                        let rm = draw(self, k - 1)?;
                        if teacher {
                            (remasked(&read(self, &format!("samp_s{}_x_refine", k - 1))?, &rm, mask), vec![false; s])
                        } else {
                            let tie = tie.iter().zip(&rm).map(|(&t, &r)| t && r == 0).collect();
                            (remasked(ours, &rm, mask), tie)
                        }
                    }
                };
                let (sculpt, sculpt_tie) = argmax(&mut pass, &x_in, grid[k], Task::Sculptor)?;
                let into_refiner = if teacher { read(self, &format!("samp_s{k}_x_sculpt"))? } else { sculpt.clone() };
                let (refine, refine_tie) = argmax(&mut pass, &into_refiner, grid[k], Task::Refiner)?;
                let (acc, m) = classify(&mut pass, &refine, grid[k], scale[k])?;
                let p = format!("samp_s{k}_");
                made.push((format!("{p}x_in"), ints(&x_in), Some(in_tie)));
                made.push((format!("{p}t"), Values::Int(vec![grid[k] as i64]), None));
                made.push((format!("{p}x_sculpt"), ints(&sculpt), Some(sculpt_tie)));
                made.push((format!("{p}x_refine"), ints(&refine), Some(refine_tie.clone())));
                made.push((format!("{p}acc_prob"), Values::F32(acc), None));
                made.push((format!("{p}mask_prob"), Values::F32(m), None));
                if self.wants(&format!("{p}remask")) || self.wants(&format!("{p}x_next")) {
                    let rm = draw(self, k)?;
                    let next_tie = refine_tie.iter().zip(&rm).map(|(&t, &r)| t && r == 0).collect();
                    made.push((format!("{p}x_next"), ints(&remasked(&refine, &rm, mask)), Some(next_tie)));
                    made.push((format!("{p}remask"), Values::Int(rm), None));
                }
                prev = Some((refine, refine_tie));
            }
        }

        // The whole run (samp_full_*): T steps given the recorded re-mask draws.
        if wants_full {
            let all = full_remask.clone().ok_or_else(|| {
                ModelError::Input("samp_full_remask: the recorded re-mask draws of the whole run are missing".into())
            })?;
            let (rec_sculpt, rec_refine) = if teacher {
                (read(self, "samp_full_x_sculpt")?, read(self, "samp_full_x_refine")?)
            } else {
                (Vec::new(), Vec::new())
            };
            let (mut sculpt_all, mut refine_all) = (Vec::with_capacity(steps * s), Vec::with_capacity(steps * s));
            let (mut sculpt_ties, mut refine_ties) = (Vec::with_capacity(steps * s), Vec::with_capacity(steps * s));
            for k in 0..steps {
                let x_in = if k == 0 {
                    vec![mask; s]
                } else {
                    let z = if teacher { &rec_refine[(k - 1) * s..k * s] } else { &refine_all[(k - 1) * s..k * s] };
                    remasked(z, &row(&all, k - 1), mask)
                };
                let (sculpt, st) = argmax(&mut pass, &x_in, grid[k], Task::Sculptor)?;
                let into_refiner = if teacher { rec_sculpt[k * s..(k + 1) * s].to_vec() } else { sculpt.clone() };
                let (refine, rt) = argmax(&mut pass, &into_refiner, grid[k], Task::Refiner)?;
                sculpt_all.extend(sculpt);
                sculpt_ties.extend(st);
                refine_all.extend(refine);
                refine_ties.extend(rt);
            }
            let last = refine_all[(steps - 1) * s..].to_vec();
            let last_tie = refine_ties[(steps - 1) * s..].to_vec();
            // The final mesh: the released detokeniser of the last x_refine (§5), a face uncertain
            // where any of its nine tokens is.
            let soup = ReleasedTokenizer::new(cfg.bins)?.detokenize(&last);
            let mesh: Vec<f32> = soup.faces().iter().flatten().flatten().copied().collect();
            let mesh_tie = last_tie.chunks(9).flat_map(|f| vec![f.iter().any(|&t| t); 9]).collect();
            made.push(("samp_full_x_sculpt".into(), ints(&sculpt_all), Some(sculpt_ties)));
            made.push(("samp_full_x_refine".into(), ints(&refine_all), Some(refine_ties)));
            made.push(("samp_full_final".into(), ints(&last), Some(last_tie)));
            made.push(("samp_full_final_mesh".into(), Values::F32(mesh), Some(mesh_tie)));
            made.push(("samp_full_remask".into(), Values::Int(all), None));
        }
        for (n, v, t) in made {
            self.put(n, v, t);
        }
        Ok(())
    }

    /// The `tok*_{group}_{stage}` outputs (§5): the released tokenizer on `{prefix}_{group}_raw_*`
    /// (or `tok_{group}_raw_*` for a `tok{R}` variant of a recorded mesh), with R bins.
    fn tokenizer(&mut self, prefix: &str, group: &str) -> Result<()> {
        let bins = match prefix.strip_prefix("tok").filter(|r| !r.is_empty()) {
            Some(r) => r.parse::<u32>().map_err(|_| ModelError::Input(format!("{prefix}_{group}: bad bin count")))?,
            None => self.tokenizer_bins()?,
        };
        let input = if self.fx.has_recorded(&format!("{prefix}_{group}_raw_vertices")) {
            prefix.to_string()
        } else {
            "tok".into()
        };
        let (_, rv) = self.recorded(&format!("{input}_{group}_raw_vertices"))?;
        let (_, rf) = self.recorded(&format!("{input}_{group}_raw_faces"))?;
        let raw_v: Vec<[f64; 3]> = rv.to_f64().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let name = format!("{input}_{group}_raw_faces");
        let raw_f: Vec<[u32; 3]> =
            rf.ints(&name)?.chunks_exact(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect();
        let tok = ReleasedTokenizer::new(bins)?;
        let key = |stage: &str| format!("{prefix}_{group}_{stage}");
        let wants = |r: &Self, stage: &str| r.wants(&key(stage));
        if wants(self, "zup_vertices") {
            let v = raw_v.iter().flat_map(|&v| UpAxis::Y.to_internal_matmul(v)).collect();
            self.put(key("zup_vertices"), Values::F64(v), None);
        }
        if wants(self, "norm_vertices") {
            let v = tok.normalize_vertices(&raw_v)?.into_iter().flatten().collect();
            self.put(key("norm_vertices"), Values::F64(v), None);
        }
        if wants(self, "quant_vertices") {
            let q = tok.quantize_vertices(&raw_v)?;
            self.put(key("quant_vertices"), Values::Int(q.iter().flatten().map(|&c| c as i64).collect()), None);
        }
        let t = tok.tokenize(&raw_v, &raw_f)?;
        let zyx = t.vertices.iter().flat_map(|&[x, y, z]| [z, y, x]).map(|c| c as i64).collect();
        self.put(key("clean_vertices_zyx"), Values::Int(zyx), None);
        self.put(key("clean_faces"), Values::Int(t.faces.iter().flatten().map(|&c| c as i64).collect()), None);
        let ids = tok.encode(&raw_v, &raw_f)?;
        let recon = tok.detokenize(&ids);
        let flat = |s: &tssr_mesh::tokenizer::TriangleSoup| s.faces().iter().flatten().flatten().copied().collect();
        self.put(key("ids"), ints(&ids), None);
        self.put(key("recon"), Values::F32(flat(&recon)), None);
        self.put(key("recon_yup"), Values::F32(flat(&recon.to_y_up_f16())), None);
        Ok(())
    }

    /// R of the fixture's tokenizer (`tokenizer/tokenizer_config.json`).
    fn tokenizer_bins(&self) -> Result<u32> {
        let path = self.fx.checkpoint().join("tokenizer/tokenizer_config.json");
        let cfg: super::config::TokenizerConfig = super::config::read_json(&path)?;
        Ok(cfg.n_discrete_size as u32)
    }
}

/// `seq{i}_flag{f}_{logits,acc,context_full}[_evalcast]` → (`seq{i}`, f, evalcast).
fn parse_seq(name: &str) -> Option<(String, u32, bool)> {
    let (seq, rest) = name.split_once("_flag")?;
    if !seq.starts_with("seq") || !seq[3..].chars().all(|c| c.is_ascii_digit()) || seq.len() == 3 {
        return None;
    }
    let (flag, what) = rest.split_once('_')?;
    let (what, evalcast) = match what.strip_suffix("_evalcast") {
        Some(w) => (w, true),
        None => (what, false),
    };
    matches!(what, "logits" | "acc" | "context_full").then(|| Some((seq.to_string(), flag.parse().ok()?, evalcast)))?
}

/// The tokenizer stages, longest first so that `recon_yup` is not read as `recon`.
const TOK_STAGES: [&str; 8] = [
    "clean_vertices_zyx",
    "quant_vertices",
    "norm_vertices",
    "zup_vertices",
    "clean_faces",
    "recon_yup",
    "recon",
    "ids",
];

/// `tok[R]_{group}_{stage}` → (`tok[R]`, group, stage).
fn parse_tok(name: &str) -> Option<(String, String, &'static str)> {
    let (prefix, rest) = name.split_once('_')?;
    if !prefix.starts_with("tok") || !prefix[3..].chars().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let stage = TOK_STAGES.iter().find(|s| rest.ends_with(&format!("_{s}")))?;
    let group = &rest[..rest.len() - stage.len() - 1];
    (!group.is_empty()).then(|| (prefix.to_string(), group.to_string(), *stage))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_parse() {
        assert_eq!(parse_seq("seq0_flag1_logits"), Some(("seq0".into(), 1, false)));
        assert_eq!(parse_seq("seq12_flag0_acc_evalcast"), Some(("seq12".into(), 0, true)));
        assert_eq!(parse_seq("seq0_flag1_inter_L0_pre_out"), None);
        assert_eq!(parse_seq("seq_flag1_logits"), None);
        assert_eq!(parse_tok("tok_box_tie_recon_yup"), Some(("tok".into(), "box_tie".into(), "recon_yup")));
        assert_eq!(
            parse_tok("tok1024_obj9_clean_vertices_zyx"),
            Some(("tok1024".into(), "obj9".into(), "clean_vertices_zyx"))
        );
        assert_eq!(parse_tok("tok_obj9_raw_faces"), None);
        assert_eq!(parse_tok("token_x_ids"), None);
        assert!(is_excluded("samp_s0_sculpt_gap") && is_excluded("seq0_rope_face_table") && is_excluded("samp_h"));
        assert!(!is_excluded("samp_full_final"));
    }
}
