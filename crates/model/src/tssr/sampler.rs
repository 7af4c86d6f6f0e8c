//! Inference (method.md §5): the hybrid sampler of Algorithm 2 (sculptor, refiner, φ re-masking) and
//! the mask-only sampler (the sculptor alone with low-confidence unmasking) it is ablated against.

use candle_core::{DType, Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tssr_mesh::tokenizer::{DecodeOptions, FaceCount, FaceGrammar, TokenSeq, Vocab, TOKENS_PER_FACE};
use tssr_mesh::PointCloud;

use super::canvas::Canvas;
use super::noise::kappa;
use super::released_sampler;
use crate::config::Config;
use crate::error::{ModelError, Result};
use crate::nn::context::Task;
use crate::tssr::network::{LevelInputs, TssrNet};

/// Which sampler.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Algorithm 2: sculptor → refiner → φ re-masking.
    #[default]
    Hybrid,
    /// The sculptor alone, unmasking its most confident predictions on the κ schedule.
    MaskOnly,
    /// The authors' released sampler ([`crate::tssr::released_sampler`]): argmax sculptor, argmax
    /// refiner and a classifier pass per step, re-masking with probability (1 − p)·s_k; T = 200 in
    /// the release. The other options do not apply (it is the release, exactly).
    Released,
}

/// Sampler settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplerOptions {
    /// Which sampler runs.
    pub method: Method,
    /// T: denoising steps.
    pub steps: usize,
    /// σ: re-mask the refiner's tokens whose φ confidence is below this (hybrid only).
    pub sigma: f64,
    /// τ: 0 takes the argmax of the sculptor; > 0 samples from softmax(ℓ/τ).
    ///
    /// Greedy decoding is degenerate for this network at the first step: from 9N [MASK] tokens every
    /// face has the same input and, with only relative (RoPE) positions, the same logits, so argmax
    /// writes one face N times. Sampling (τ > 0, as training's refiner inputs are sampled) breaks
    /// the symmetry.
    pub temperature: f64,
    /// Also re-mask (before any low-φ token, within the same cap) every face of z that is
    /// degenerate (a repeated vertex) or repeats an earlier face: they cannot survive decoding, and
    /// re-masking them gives those positions another draw. An addition to Algorithm 2 (off = exact).
    pub remask_invalid: bool,
    /// Hybrid: the refiner's answer z commits whole faces that the face grammar accepts
    /// ([`FaceGrammar`] with `weld`): a face of z the grammar refuses becomes the most likely
    /// accepted face under the refiner's logits (searched over each token's likeliest bins); a face
    /// with none there is left to `remask_invalid`. An addition to Algorithm 2 (off = exact). The AR
    /// baseline reads it too: its logits masked by [`tssr_mesh::tokenizer::SequenceGrammar`], and
    /// exactly N faces.
    pub face_grammar: bool,
    /// Hybrid, with `remask_invalid`: the edge rule between faces. The faces of z are taken in order
    /// of confidence (mean φ of their tokens, most confident first); a face that would give an edge
    /// (between exactly equal vertices) a third face is re-masked like an invalid one, so that its
    /// positions get another draw. In the last step, where nothing can be re-masked, such a face
    /// becomes instead the likeliest face the grammar accepts whose edges have room and that repeats
    /// no face (with `face_grammar`). An addition to Algorithm 2 (off = the faces as decoded).
    pub edge_rule: bool,
    /// Hybrid: stop after a step that re-masks nothing (the refiner and φ accept every token), before
    /// T steps. Off = exactly T steps, as Algorithm 2.
    pub early_stop: bool,
    /// The AR baseline only: sample among the k most likely classes (0: all).
    pub top_k: usize,
    /// Seed of the sampler's draws.
    pub seed: u64,
    /// Weld vertices within this many bins when the tokens are decoded into a mesh (0: the exact
    /// detokenizer).
    pub weld: u32,
    /// Welding skips a merge that would give an edge a third face
    /// ([`DecodeOptions::manifold_weld`]; an addition, off = every merge within `weld` bins).
    /// Settings stored before it existed read as off.
    #[serde(default)]
    pub manifold_weld: bool,
    /// After decoding, keep at most two faces per edge (and no repeated face), dropping the later
    /// ones ([`tssr_mesh::topology::keep_manifold_edges`]; an addition, off = the decoded mesh).
    pub manifold: bool,
    /// After decoding, move each vertex by at most this many bins per axis so that the faces fit
    /// the input points nearest them, never flipping a face ([`tssr_mesh::fit`]; an addition,
    /// 0 = off: the vertices stay on the decoder's grid). Settings stored before it existed read
    /// as off.
    #[serde(default)]
    pub fit: f64,
    /// After decoding, fitting and the candidate choice, wind each face to face the input points'
    /// normals, and consistently with its neighbours where the points say little
    /// ([`tssr_mesh::orient`]; an addition, off = each face wound as decoded). It moves no vertex,
    /// so no distance metric changes. Settings stored before it existed read as off.
    #[serde(default)]
    pub orient: bool,
    /// Sample this many meshes (the first with `seed`, the others with seeds drawn from it) and keep
    /// the one whose surface is closest to the input points (Chamfer distance,
    /// [`tssr_mesh::metrics::chamfer_to_points`], after decoding and fitting): an addition, 1 = one
    /// run. Costs as many sampler runs. Settings stored before it existed read as 1.
    #[serde(default = "one")]
    pub candidates: usize,
    /// Which candidates see the input turned about the up axis, square to its footprint
    /// ([`Turn`]; an addition, [`Turn::None`] = every one as given; generation only, edits see the
    /// input as given). Settings stored before it existed read as none.
    #[serde(default)]
    pub turn: Turn,
}

/// Which runs see the input turned about the up axis so that the smallest rectangle holding it,
/// seen from above, is square to the axes ([`tssr_mesh::footprint::Footprint::smallest_turn`]),
/// as the training shapes' walls are (procedural shapes turned by quarter turns, meshes modelled
/// square to the axes): an addition for inputs at any yaw. Such a run samples in the turned frame
/// and its mesh is turned back; a footprint already square to the axes turns nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Every run sees the input as given.
    #[default]
    None,
    /// Every run sees the input turned.
    Footprint,
    /// The candidates alternate: the first (and every other) as given, the second (and every
    /// other) turned; the one closest to the input points is kept, as always.
    Alternate,
}

impl Turn {
    /// Every turn setting, in the order of [`Turn::NAMES`].
    pub const ALL: [Turn; 3] = [Turn::None, Turn::Footprint, Turn::Alternate];
    /// The names the front ends take (`--turn`, Python's `turn=`).
    pub const NAMES: [&'static str; 3] = ["none", "footprint", "alternate"];

    /// This setting's name.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Whether candidate `k` (from 0) sees the input turned.
    pub fn turns(self, k: usize) -> bool {
        match self {
            Turn::None => false,
            Turn::Footprint => true,
            Turn::Alternate => k % 2 == 1,
        }
    }
}

impl Method {
    /// Every sampler, in the order of [`Method::NAMES`].
    pub const ALL: [Method; 3] = [Method::Hybrid, Method::MaskOnly, Method::Released];
    /// The names the front ends take (`--method`, Python's `method=`; `_` reads as `-`).
    pub const NAMES: [&'static str; 3] = ["hybrid", "mask-only", "released"];

    /// This sampler's name.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::str::FromStr for Method {
    type Err = UnknownName;
    fn from_str(s: &str) -> std::result::Result<Method, UnknownName> {
        by_name("method", s, &Self::NAMES, &Self::ALL)
    }
}

impl std::str::FromStr for Turn {
    type Err = UnknownName;
    fn from_str(s: &str) -> std::result::Result<Turn, UnknownName> {
        by_name("turn", s, &Self::NAMES, &Self::ALL)
    }
}

/// A name that is none of an option's choices.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{option} must be {}, got {got:?}", choices(names))]
pub struct UnknownName {
    /// The option (the CLI's flag without `--`).
    pub option: &'static str,
    /// What was given.
    pub got: String,
    /// The choices.
    pub names: &'static [&'static str],
}

/// `"a", "b" or "c"`.
fn choices(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

fn by_name<T: Copy>(
    option: &'static str,
    s: &str,
    names: &'static [&'static str],
    all: &[T],
) -> std::result::Result<T, UnknownName> {
    let wanted = s.replace('_', "-");
    names.iter().position(|n| *n == wanted).map(|i| all[i]).ok_or_else(|| UnknownName {
        option,
        got: s.to_string(),
        names,
    })
}

fn one() -> usize {
    1
}

/// A sampler setting out of its range: `name` is the [`SamplerOptions`] field (the CLI's flag with
/// `-` for `_`), `problem` what is wrong with its value.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{name} {problem}")]
pub struct InvalidOption {
    /// The field.
    pub name: &'static str,
    /// What is wrong, e.g. "must be a finite number ≥ 0, got -1".
    pub problem: String,
}

impl Default for SamplerOptions {
    fn default() -> Self {
        // Tuned on 32 held-out validation shapes with the stage-1 model (weights/README.md):
        // τ = 1 beat 0.7 and greedy (on the stage-7 model 0.7 and 0.85 were within seed noise);
        // re-masking invalid faces beat exact Algorithm 2; hybrid beat mask-only. The face grammar, on 64 validation shapes of
        // 12–200 faces: median F1 0.170 → 0.216, faces out / asked 0.49 → 0.75 (docs/results.md).
        SamplerOptions {
            method: Method::Hybrid,
            // T = 3 with 3 candidates (below): on the stage-7 model T = 3 / 5 / 8 / 12 alone were within
            // seed noise (mean of three seeds' median F1 0.498 / 0.505 / 0.502 / 0.495), and 3 steps
            // make room for more candidates (weights/README.md, sampler settings).
            steps: 3,
            // σ = 0.2, re-tuned on the stage-11 model, 128 validation shapes, seeds 0 / 1 / 2 (2
            // candidates, T = 3): mean of the median F1 0.578 (σ 0.5) → 0.598 (0.3) → 0.603 (0.2) →
            // 0.591 (0.1); σ 0.3 and 0.7 had been within seed noise on the stage-7 model.
            sigma: 0.2,
            temperature: 1.0,
            remask_invalid: true,
            face_grammar: true,
            // With the last step's commit, on 64 validation shapes (stage-4 model): median F1 0.331 →
            // 0.375, outputs without a non-manifold edge 9 % → 27 %, faces out / asked 0.89 → 0.96
            // (weights/README.md); re-masking alone had shown no gain on the stage-2 model.
            edge_rule: true,
            early_stop: true,
            top_k: 0,
            seed: 0,
            // Welding within 2 bins, skipping merges that would crowd an edge, on 64 validation
            // shapes (stage-5 model), against within 1 bin unguarded: median F1 0.400 → 0.422, outputs
            // without a non-manifold edge 25 % → 100 %, faces out / asked 0.95 → 0.99; more cracks
            // (median boundary edges 43 → 77) (docs/results.md, levers).
            weld: 2,
            manifold_weld: true,
            manifold: false,
            // Fitting the vertices within 3 bins, on 64 validation shapes over sampler seeds 0 / 1 / 2
            // (stage-5 model): median F1 0.422 / 0.393 / 0.420 → 0.481 / 0.453 / 0.509, mean 0.422 /
            // 0.402 / 0.410 → 0.498 / 0.480 / 0.499; 1.5 and 2 bins gained less on the mean, 4 no more
            // (docs/results.md, levers).
            fit: 3.0,
            // On the stage-9 model's outputs for 64 validation shapes: facing (NC with the sign kept)
            // 0.456 → 0.637, misoriented edges 1,338 → 758; no distance metric can change (no vertex
            // moves) (tssr_mesh::orient, docs/results.md).
            orient: true,
            // The best of 3 candidates at T = 3 and σ = 0.2, on 128 validation shapes over sampler
            // seeds 0 / 1 / 2 (stage-11 model): median F1 0.582 / 0.569 / 0.584 (2 candidates, σ 0.5,
            // the defaults before) → 0.624 / 0.616 / 0.628, at 0.8 s instead of 0.6 s per 100-face mesh
            // on 2 cores (AMD EPYC): the best F1 within the ≤ 1 s aim; 2 candidates at σ 0.2 gave
            // 0.616 / 0.602 / 0.591 (weights/README.md, sampler settings).
            candidates: 3,
            // Candidates 0 and 2 as given, 1 turned square to its footprint, on 128 validation shapes
            // (stage-19 model, sampler seeds 0 / 1 / 2): quarter-turn yaw median F1 0.765 / 0.745 /
            // 0.777 (none) → 0.766 / 0.754 / 0.785 (mean 0.744 / 0.744 / 0.752 → 0.746 / 0.746 /
            // 0.758); every candidate turned lost there (0.750 / 0.726 / 0.771). Free yaw (seed 0):
            // 0.518 → 0.750 (every one turned: 0.762) (weights/README.md, sampler settings).
            turn: Turn::Alternate,
        }
    }
}

impl SamplerOptions {
    /// The largest [`SamplerOptions::fit`], in bins: beyond a few bins the fit would reshape the
    /// mesh rather than undo the grid's rounding and one-bin token errors.
    pub const MAX_FIT: f64 = 4.0;
    /// The most steps a run may take.
    pub const MAX_STEPS: usize = 10_000;
    /// The largest welding distance, in bins.
    pub const MAX_WELD: u32 = 8;
    /// The most candidates a run may sample.
    pub const MAX_CANDIDATES: usize = 64;
    /// T of the authors' released sampler.
    pub const RELEASED_STEPS: usize = 200;

    /// The defaults for `method`: the tuned ones, except for the released sampler, whose defaults
    /// are the release's (T = 200, one run).
    pub fn for_method(method: Method) -> SamplerOptions {
        match method {
            Method::Released => {
                SamplerOptions { method, steps: Self::RELEASED_STEPS, candidates: 1, ..Default::default() }
            }
            _ => SamplerOptions { method, ..Default::default() },
        }
    }

    /// Check every setting's range (the front ends' shared rules; the sampler refuses what fails).
    pub fn check(&self) -> std::result::Result<(), InvalidOption> {
        let fail = |name, problem: String| Err(InvalidOption { name, problem });
        if !(1..=Self::MAX_STEPS).contains(&self.steps) {
            return fail("steps", format!("must be in 1..={}, got {}", Self::MAX_STEPS, self.steps));
        }
        if !self.sigma.is_finite() {
            return fail("sigma", format!("must be a finite number, got {}", self.sigma));
        }
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return fail("temperature", format!("must be a finite number ≥ 0, got {}", self.temperature));
        }
        if self.weld > Self::MAX_WELD {
            return fail("weld", format!("must be in 0..={}, got {}", Self::MAX_WELD, self.weld));
        }
        if !(self.fit.is_finite() && (0.0..=Self::MAX_FIT).contains(&self.fit)) {
            return fail("fit", format!("must be a number of bins in 0..={}, got {}", Self::MAX_FIT, self.fit));
        }
        if !(1..=Self::MAX_CANDIDATES).contains(&self.candidates) {
            return fail("candidates", format!("must be in 1..={}, got {}", Self::MAX_CANDIDATES, self.candidates));
        }
        Ok(())
    }

    /// How the sampled tokens are decoded into a mesh.
    pub fn decode_options(&self) -> DecodeOptions {
        DecodeOptions::welding(self.weld, self.manifold_weld)
    }
}

/// What one step produced (for progress bars and `--save-steps`).
pub struct StepReport<'a> {
    /// 0-based step index k.
    pub step: usize,
    /// Steps planned in all (T).
    pub steps: usize,
    /// The sequence after the step: the refiner's answer z before re-masking (hybrid), or the partly
    /// unmasked x with [MASK] still in it (mask-only).
    pub tokens: &'a [u32],
    /// Positions left as [MASK] for the next step.
    pub masked: usize,
}

/// The network's point-cloud input `[1, P, 6]` for `cloud` (in the unit frame, scaled to the
/// encoder's frame by [`Config::point_scale`]), which must have exactly the config's point count
/// ([`PointCloud`] holds only finite values).
pub fn cloud_tensor(cfg: &Config, cloud: &PointCloud, device: &Device) -> Result<Tensor> {
    let p = cfg.points;
    if cloud.len() != p {
        return Err(ModelError::Input(format!("the model takes {p} points, got {}", cloud.len())));
    }
    let scale = cfg.point_scale();
    let mut v = Vec::with_capacity(p * 6);
    for (q, n) in cloud.points().iter().zip(cloud.normals()) {
        v.extend(q.iter().map(|c| c * scale));
        v.extend_from_slice(n);
    }
    Ok(Tensor::from_vec(v, (1, p, 6), device)?)
}

/// Decode one row of logits: argmax at τ = 0, else a Gumbel-max sample of softmax(ℓ/τ).
fn decode_row(row: &[f32], temperature: f64, rng: &mut impl Rng) -> u32 {
    let mut best = (f32::NEG_INFINITY, 0u32);
    for (c, &l) in row.iter().enumerate() {
        let score = if temperature > 0.0 {
            let u: f32 = rng.random::<f32>().max(f32::MIN_POSITIVE);
            l / temperature as f32 - (-u.ln()).ln()
        } else {
            l
        };
        if score > best.0 {
            best = (score, c as u32);
        }
    }
    best.1
}

/// The new faces of `tokens` (9 per face) that cannot survive decoding: a repeated vertex, or the
/// same vertex set as a kept face or an earlier new one. Kept faces are never returned.
fn invalid_faces(tokens: &[u32], canvas: &Canvas) -> Vec<usize> {
    let vertex_set = |f: usize| Taken::set_of(&tokens[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE]);
    let n = canvas.faces().get();
    let mut seen: std::collections::HashSet<_> = (0..n).filter(|&f| canvas.is_kept(f)).map(vertex_set).collect();
    let mut bad = Vec::new();
    for f in (0..n).filter(|&f| !canvas.is_kept(f)) {
        let v = vertex_set(f);
        if v[0] == v[1] || v[1] == v[2] || !seen.insert(v) {
            bad.push(f);
        }
    }
    bad
}

/// A face's three vertices (z, y, x bins) from its 9 tokens.
fn corners(t: &[u32]) -> [[u32; 3]; 3] {
    [[t[0], t[1], t[2]], [t[3], t[4], t[5]], [t[6], t[7], t[8]]]
}

/// Faces taken so far, for the edge rule: how many use each edge (between exactly equal vertices),
/// and their vertex sets.
#[derive(Default)]
struct Taken {
    edges: std::collections::HashMap<([u32; 3], [u32; 3]), u8>,
    sets: std::collections::HashSet<[[u32; 3]; 3]>,
}

impl Taken {
    fn edge_keys(t: &[u32]) -> [([u32; 3], [u32; 3]); 3] {
        let v = corners(t);
        [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])].map(|(a, b)| if a < b { (a, b) } else { (b, a) })
    }
    fn set_of(t: &[u32]) -> [[u32; 3]; 3] {
        let mut v = corners(t);
        v.sort_unstable();
        v
    }
    /// Whether `t` would give no edge a third face.
    fn has_room(&self, t: &[u32]) -> bool {
        Taken::edge_keys(t).iter().all(|e| self.edges.get(e).copied().unwrap_or(0) < 2)
    }
    /// Whether `t` has the vertex set of a taken face.
    fn repeats(&self, t: &[u32]) -> bool {
        self.sets.contains(&Taken::set_of(t))
    }
    fn take(&mut self, t: &[u32]) {
        for e in Taken::edge_keys(t) {
            *self.edges.entry(e).or_insert(0) += 1;
        }
        self.sets.insert(Taken::set_of(t));
    }
}

/// The order in which the edge rule takes faces: the kept faces first, then the new ones (not in
/// `skip`) by their tokens' mean confidence `p`, most confident first.
fn edge_rule_order(n: usize, p: &[f32], skip: &[usize], canvas: &Canvas) -> Vec<usize> {
    let mean = |f: usize| p[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE].iter().sum::<f32>();
    let (mut kept, mut new): (Vec<usize>, Vec<usize>) =
        (0..n).filter(|f| !skip.contains(f)).partition(|&f| canvas.is_kept(f));
    new.sort_by(|&a, &b| mean(b).total_cmp(&mean(a)).then(a.cmp(&b)));
    kept.append(&mut new);
    kept
}

/// The new faces of `tokens` that would give an edge a third face, taking faces in
/// [`edge_rule_order`].
fn overfull_edge_faces(tokens: &[u32], p: &[f32], skip: &[usize], canvas: &Canvas) -> Vec<usize> {
    let mut taken = Taken::default();
    let mut bad = Vec::new();
    for f in edge_rule_order(tokens.len() / TOKENS_PER_FACE, p, skip, canvas) {
        let t = &tokens[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE];
        if !canvas.is_kept(f) && !taken.has_room(t) {
            bad.push(f);
        } else {
            taken.take(t);
        }
    }
    bad.sort_unstable();
    bad
}

/// The 9 rows of log-probabilities of face `f` under the logits `l` (`[S, V]` row-major).
fn face_log_probs(l: &[f32], f: usize, v: usize) -> Vec<Vec<f32>> {
    (0..TOKENS_PER_FACE)
        .map(|j| {
            let row = &l[(f * TOKENS_PER_FACE + j) * v..][..v];
            let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let lse = m + row.iter().map(|&x| (x - m).exp()).sum::<f32>().ln();
            row.iter().map(|&x| x - lse).collect()
        })
        .collect()
}

/// Replace each new face of `z` that `grammar` refuses by the most likely face it accepts under the
/// logits `l` (`[S, V]` row-major), where there is one among each token's likeliest bins.
fn commit_valid_faces(z: &mut [u32], l: &[f32], v: usize, grammar: FaceGrammar, canvas: &Canvas) {
    for (f, face) in z.chunks_exact_mut(TOKENS_PER_FACE).enumerate() {
        if canvas.is_kept(f) || grammar.accepts(face) {
            continue;
        }
        let rows = face_log_probs(l, f, v);
        let refs: Vec<&[f32]> = rows.iter().map(Vec::as_slice).collect();
        if let Some((best, _)) = grammar.best_face(&refs) {
            face.copy_from_slice(&best);
        }
    }
}

/// The edge rule where re-masking cannot act (the last step re-masks nothing): faces are taken in
/// [`edge_rule_order`]; a new face that would give an edge a third face or repeat a taken face
/// becomes the likeliest face `grammar` accepts that does neither (under the logits `l`), where the
/// candidates hold one; else it stays, for decoding and the manifold filter to drop.
fn commit_edge_valid_faces(z: &mut [u32], l: &[f32], v: usize, grammar: FaceGrammar, p: &[f32], canvas: &Canvas) {
    let mut taken = Taken::default();
    for f in edge_rule_order(z.len() / TOKENS_PER_FACE, p, &[], canvas) {
        let face = &mut z[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE];
        if !canvas.is_kept(f) && (!taken.has_room(face) || taken.repeats(face)) {
            let rows = face_log_probs(l, f, v);
            let refs: Vec<&[f32]> = rows.iter().map(Vec::as_slice).collect();
            match grammar.best_face_where(&refs, |c| taken.has_room(c) && !taken.repeats(c)) {
                Some((best, _)) => face.copy_from_slice(&best),
                None => continue,
            }
        }
        taken.take(face);
    }
}

/// Softmax probability of class `c` in `row`.
fn prob_of(row: &[f32], c: u32) -> f32 {
    let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let z: f32 = row.iter().map(|&l| (l - m).exp()).sum();
    (row[c as usize] - m).exp() / z
}

/// The point latents of `points` `[1, P, 6]`: for an encoder with a KL layer (the released
/// Michelangelo) a posterior sample with ε ~ N(0, 1) from `rng`, as the released pipeline samples it.
pub fn encode(net: &TssrNet, points: &Tensor, rng: &mut impl Rng) -> Result<Tensor> {
    let encoder = &net.context.encoder;
    match encoder.posterior_shape() {
        None => encoder.forward(points),
        Some((l, e)) => {
            let b = points.dim(0)?;
            let eps: Vec<f32> = (0..b * l * e).map(|_| standard_normal(rng)).collect();
            let eps = Tensor::from_vec(eps, (b, l, e), points.device())?;
            encoder.latents(points, crate::nn::michelangelo::Posterior::Sample(&eps))
        }
    }
}

/// A standard normal draw (Box–Muller).
fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Generate `faces` faces for `cloud`: exactly 9N coordinate tokens after `opts.steps` steps (fewer
/// with `early_stop` when a step re-masks nothing).
pub fn sample_tokens(
    net: &TssrNet,
    cloud: &PointCloud,
    faces: FaceCount,
    opts: &SamplerOptions,
    on_step: impl FnMut(&StepReport<'_>),
) -> Result<TokenSeq> {
    sample_canvas(net, cloud, &Canvas::blank(faces), opts, on_step)
}

/// Fill the new slots of `canvas` for `cloud` (plain generation: a blank canvas); the kept faces'
/// tokens come back unchanged at their positions (method.md §5.3).
///
/// Work shared by all steps is done once: the point latents (the encoder runs once per mesh), the
/// rotary tables and level masks; the sculptor pass is skipped when nothing is masked.
pub fn sample_canvas(
    net: &TssrNet,
    cloud: &PointCloud,
    canvas: &Canvas,
    opts: &SamplerOptions,
    mut on_step: impl FnMut(&StepReport<'_>),
) -> Result<TokenSeq> {
    let cfg = net.config();
    let faces = canvas.faces();
    cfg.check_faces(faces.get())?;
    opts.check().map_err(|e| ModelError::Input(format!("sampler: {e}")))?;
    let device = net.device().clone();
    let vocab = Vocab::new(cfg.bins)?;
    let v = cfg.bins as usize;
    let s = faces.tokens();
    let points = cloud_tensor(cfg, cloud, &device)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let latents = encode(net, &points, &mut rng)?;
    let levels = LevelInputs::new(cfg, s, None, &device)?;
    let mask = vocab.mask();
    let t_steps = opts.steps;

    let logits_of = |x: &[u32], t: f64, task: Task, conf: bool| -> Result<(Vec<f32>, Option<Vec<f32>>)> {
        let ctx = net.context_tokens(&latents, &Tensor::new(&[t as f32], &device)?, task)?;
        let o = net.forward(&Tensor::from_vec(x.to_vec(), (1, s), &device)?, &levels, &ctx, conf)?;
        let l: Vec<f32> = o.logits.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        let c = match o.confidence {
            Some(c) => Some(c.flatten_all()?.to_vec1()?),
            None => None,
        };
        Ok((l, c))
    };

    if opts.method == Method::Released {
        if canvas.kept_faces() > 0 {
            return Err(ModelError::Input(
                "the released sampler cannot keep faces (it re-masks every position); edit with the hybrid or mask-only sampler".into(),
            ));
        }
        let mut pass = |x: &[u32], t: u32, task: Task, conf: bool| logits_of(x, t as f64 / 1000.0, task, conf);
        let out = released_sampler::run(&mut pass, s, v, mask, t_steps, &mut rng, |k, z, masked| {
            on_step(&StepReport { step: k, steps: t_steps, tokens: z, masked })
        })?;
        return Ok(TokenSeq::new(out)?);
    }

    // Kept tokens are fixed: never masked, never changed, and not in the re-masking budget, which is
    // a share of the free positions (all of them in plain generation).
    let fixed = canvas.fixed_tokens();
    let free = fixed.iter().filter(|&&f| !f).count();
    // Editing always applies the edge rule against kept faces (a new face must not give a kept edge a
    // third face); plain generation only with `edge_rule`.
    let edge_rule = opts.edge_rule || canvas.kept_faces() > 0;
    let mut x = canvas.start(mask);
    for k in 0..t_steps {
        let t = k as f64 / t_steps as f64;
        // The most positions that may stay masked after step k (0 after the last step).
        let cap = if k + 1 == t_steps {
            0
        } else {
            (free as f64 * (1.0 - kappa((k + 1) as f64 / t_steps as f64))).floor() as usize
        };
        match opts.method {
            Method::Hybrid => {
                // Line 1: y = x, masked positions filled by the sculptor (skipped when nothing is masked:
                // then y = x).
                let mut y = x.clone();
                if x.contains(&mask) {
                    let (lm, _) = logits_of(&x, t, Task::Sculptor, false)?;
                    for i in 0..s {
                        if x[i] == mask {
                            y[i] = decode_row(&lm[i * v..(i + 1) * v], opts.temperature, &mut rng);
                        }
                    }
                }
                // Line 2: the refiner's answer z and its confidence p = sigmoid(φ).
                let (lu, phi) = logits_of(&y, t, Task::Refiner, true)?;
                let mut z: Vec<u32> = (0..s)
                    .map(|i| if fixed[i] { x[i] } else { decode_row(&lu[i * v..(i + 1) * v], 0.0, &mut rng) })
                    .collect();
                if opts.face_grammar {
                    commit_valid_faces(&mut z, &lu, v, FaceGrammar::new(opts.weld), canvas);
                }
                let phi = phi.expect("asked for φ");
                // Line 3: re-mask where p < σ, the least confident first, at most `cap` (with
                // `remask_invalid`, the tokens of faces that cannot be decoded count as p = −1).
                let mut p: Vec<f32> = phi.iter().map(|&l| 1.0 / (1.0 + (-l).exp())).collect();
                if edge_rule && opts.face_grammar && cap == 0 {
                    // Nothing can be re-masked now: the edge rule commits faces that obey it instead.
                    commit_edge_valid_faces(&mut z, &lu, v, FaceGrammar::new(opts.weld), &p, canvas);
                }
                if opts.remask_invalid {
                    let mut bad = invalid_faces(&z, canvas);
                    if edge_rule {
                        bad.extend(overfull_edge_faces(&z, &p, &bad, canvas));
                    }
                    for f in bad {
                        p[f * TOKENS_PER_FACE..(f + 1) * TOKENS_PER_FACE].fill(-1.0);
                    }
                }
                let mut unsure: Vec<(f32, usize)> = (0..s)
                    .filter(|&i| !fixed[i])
                    .map(|i| (p[i], i))
                    .filter(|&(p, _)| (p as f64) < opts.sigma || p < 0.0)
                    .collect();
                unsure.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                unsure.truncate(cap);
                on_step(&StepReport { step: k, steps: t_steps, tokens: &z, masked: unsure.len() });
                x = z;
                for &(_, i) in &unsure {
                    x[i] = mask;
                }
                if opts.early_stop && unsure.is_empty() {
                    break;
                }
            }
            Method::Released => unreachable!("returned above"),
            Method::MaskOnly => {
                let (lm, _) = logits_of(&x, t, Task::Sculptor, false)?;
                let mut cands: Vec<(f32, usize, u32)> = (0..s)
                    .filter(|&i| x[i] == mask)
                    .map(|i| {
                        let row = &lm[i * v..(i + 1) * v];
                        let c = decode_row(row, opts.temperature, &mut rng);
                        (prob_of(row, c), i, c)
                    })
                    .collect();
                // Unmask the most confident until only `cap` stay masked.
                cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                let unmask = cands.len().saturating_sub(cap);
                for &(_, i, c) in &cands[..unmask] {
                    x[i] = c;
                }
                on_step(&StepReport { step: k, steps: t_steps, tokens: &x, masked: cands.len() - unmask });
            }
        }
    }
    debug_assert!(!x.contains(&mask));
    Ok(TokenSeq::new(x)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each name parses to its variant and back (`_` reads as `-`); anything else is refused with
    /// every choice listed.
    #[test]
    fn names_parse_to_their_variants() {
        for (m, n) in Method::ALL.into_iter().zip(Method::NAMES) {
            assert_eq!((n.parse::<Method>(), m.name()), (Ok(m), n));
        }
        for (t, n) in Turn::ALL.into_iter().zip(Turn::NAMES) {
            assert_eq!((n.parse::<Turn>(), t.name()), (Ok(t), n));
        }
        assert_eq!("mask_only".parse::<Method>(), Ok(Method::MaskOnly));
        let e = "fast".parse::<Method>().unwrap_err().to_string();
        assert_eq!(e, r#"method must be "hybrid", "mask-only" or "released", got "fast""#);
        let e = "Sideways".parse::<Turn>().unwrap_err().to_string();
        assert_eq!(e, r#"turn must be "none", "footprint" or "alternate", got "Sideways""#);
    }
    use crate::config::Config;
    use crate::nn::init::seeded_network;
    use crate::tssr::canvas::Slot;
    use tssr_mesh::pointcloud::sample_points;

    fn setup() -> (TssrNet, PointCloud) {
        let cfg = Config { max_faces: 20, ..Config::micro() };
        let (_, net) = seeded_network(&cfg, 5, &Device::Cpu).unwrap();
        let m = tssr_mesh::shapes::procedural(0, &Default::default()).mesh;
        let t = tssr_mesh::tokenizer::tokenize(
            &m,
            &tssr_mesh::tokenizer::TokenizerOptions {
                vocab: Vocab::new(cfg.bins).unwrap(),
                up: tssr_mesh::tokenizer::UpAxis::Z,
                normalize: true,
            },
        )
        .unwrap();
        let cloud = sample_points(&t.frame.mesh_to_unit(&m).unwrap(), cfg.points, 1).unwrap();
        (net, cloud)
    }

    #[test]
    fn every_sampler_ends_in_t_steps_with_9n_coordinates() {
        let (net, cloud) = setup();
        let vocab = Vocab::new(net.config().bins).unwrap();
        for method in [Method::Hybrid, Method::MaskOnly] {
            for (sigma, temperature) in [(0.0, 0.0), (0.9, 0.0), (1.1, 1.0)] {
                let opts = SamplerOptions {
                    method,
                    steps: 4,
                    sigma,
                    temperature,
                    remask_invalid: sigma > 1.0,
                    face_grammar: false,
                    edge_rule: sigma > 1.0,
                    early_stop: false,
                    top_k: 0,
                    seed: 2,
                    weld: 1,
                    manifold_weld: false,
                    manifold: false,
                    fit: 0.0,
                    orient: false,
                    candidates: 1,
                    turn: Turn::None,
                };
                let mut seen = Vec::new();
                let out =
                    sample_tokens(&net, &cloud, FaceCount::new(5).unwrap(), &opts, |r| seen.push((r.step, r.masked)))
                        .unwrap();
                assert_eq!(out.len(), 45);
                assert!(out.as_slice().iter().all(|&t| vocab.is_coord(t)), "{method:?} σ {sigma}");
                assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), [0, 1, 2, 3]);
                assert_eq!(seen.last().unwrap().1, 0, "nothing stays masked at the end");
                if method == Method::Hybrid && sigma == 0.0 {
                    assert!(seen.iter().all(|s| s.1 == 0), "σ = 0 re-masks nothing: {seen:?}");
                }
                // The κ cap: after step k at most ⌊S(1 − κ((k+1)/T))⌋ stay masked.
                for &(k, m) in &seen {
                    assert!(m <= (45.0 * (1.0 - kappa((k + 1) as f64 / 4.0))).floor() as usize);
                }
                // Seeded: the same settings give the same mesh.
                let again = sample_tokens(&net, &cloud, FaceCount::new(5).unwrap(), &opts, |_| {}).unwrap();
                assert_eq!(out, again);
            }
        }
    }

    #[test]
    fn early_stop_ends_after_a_step_that_remasks_nothing() {
        let (net, cloud) = setup();
        // σ = 0 and no invalid-face re-masking: step 0 re-masks nothing, so the sampler stops there.
        let opts = SamplerOptions { sigma: 0.0, remask_invalid: false, early_stop: true, ..Default::default() };
        let mut seen = Vec::new();
        let out = sample_tokens(&net, &cloud, FaceCount::new(4).unwrap(), &opts, |r| seen.push(r.step)).unwrap();
        assert_eq!(seen, [0]);
        assert_eq!(out.len(), 36);
        // σ > 1 re-masks at every step but the last (the cap is 0 there): all T steps run.
        let opts = SamplerOptions { sigma: 1.1, ..opts };
        let mut seen = Vec::new();
        sample_tokens(&net, &cloud, FaceCount::new(4).unwrap(), &opts, |r| seen.push(r.step)).unwrap();
        assert_eq!(seen.len(), opts.steps);
    }

    /// The faces of `canvas` with its new slots filled by `new`, in order.
    fn fill(canvas: &Canvas, new: &[[u32; 9]]) -> Vec<[u32; 9]> {
        let mut new = new.iter();
        let faces: Vec<[u32; 9]> = canvas
            .slots()
            .iter()
            .map(|s| match s {
                Slot::Kept(t) => *t,
                Slot::New => *new.next().expect("a face per new slot"),
            })
            .collect();
        assert!(new.next().is_none(), "a new slot per face");
        faces
    }

    #[test]
    fn invalid_faces_are_degenerate_or_repeated() {
        let a = [1, 2, 3, 4, 5, 6, 7, 8, 9];
        let rotated = [4, 5, 6, 7, 8, 9, 1, 2, 3]; // same vertex set
        let degenerate = [1, 2, 3, 1, 2, 3, 7, 8, 9];
        let other = [1, 2, 3, 4, 5, 6, 9, 9, 9];
        let seq: Vec<u32> = [a, rotated, degenerate, other].concat();
        assert_eq!(invalid_faces(&seq, &Canvas::blank(FaceCount::new(4).unwrap())), [1, 2]);
        // A kept face is never invalid: here the later kept face makes the earlier new one a repeat.
        let canvas = Canvas::place(vec![rotated, other], vec![a, degenerate]).unwrap();
        let seq = fill(&canvas, &[a, degenerate]).concat();
        assert_eq!(seq.len(), 36);
        let new: Vec<usize> = (0..4).filter(|&f| !canvas.is_kept(f)).collect();
        assert_eq!(invalid_faces(&seq, &canvas), new, "the repeat of a kept face and the degenerate face");
    }

    /// With the face grammar every output face is one the grammar accepts, even from random
    /// weights (whose argmax faces mostly are not), unless no candidate face was accepted.
    #[test]
    fn the_edge_rule_keeps_the_most_confident_two_faces_of_an_edge() {
        // Three faces on the edge (0,0,0)–(0,0,9), then one elsewhere; face 1 is the least confident.
        let faces: [[u32; 9]; 4] = [
            [0, 0, 0, 0, 0, 9, 0, 9, 0],
            [0, 0, 0, 0, 0, 9, 9, 0, 0],
            [0, 0, 0, 0, 0, 9, 5, 5, 5],
            [1, 1, 1, 2, 2, 2, 3, 1, 1],
        ];
        let tokens: Vec<u32> = faces.concat();
        let mut p = vec![0.9f32; 36];
        p[9..18].fill(0.2);
        let blank = Canvas::blank(FaceCount::new(4).unwrap());
        assert_eq!(overfull_edge_faces(&tokens, &p, &[], &blank), [1]);
        // A face already re-masked for another reason is not counted.
        assert_eq!(overfull_edge_faces(&tokens, &p, &[0], &blank), Vec::<usize>::new());
        // Kept faces count first, whatever their confidence: the least confident face is kept here,
        // so the third face on the edge is the least confident new one (face 2).
        let kept = Canvas::place(vec![faces[1]], vec![faces[0], faces[2], faces[3]]).unwrap();
        let order = fill(&kept, &[faces[0], faces[2], faces[3]]);
        let tokens: Vec<u32> = order.concat();
        let p: Vec<f32> = order.iter().flat_map(|f| [if *f == faces[2] { 0.5 } else { 0.9 }; 9]).collect();
        let third = order.iter().position(|f| *f == faces[2]).unwrap();
        assert_eq!(overfull_edge_faces(&tokens, &p, &[], &kept), [third]);
    }

    /// In the last step the edge rule cannot re-mask: the least confident face on a full edge is
    /// replaced by its likeliest accepted face whose edges have room (here one token away).
    #[test]
    fn the_last_step_commits_faces_that_obey_the_edge_rule() {
        let faces: [[u32; 9]; 3] =
            [[0, 0, 0, 0, 0, 9, 0, 9, 0], [0, 0, 0, 0, 0, 9, 9, 0, 0], [0, 0, 0, 0, 0, 9, 5, 5, 5]];
        let v = 16;
        let mut z: Vec<u32> = faces.concat();
        // Every token's own bin is the likeliest, the next bin up second.
        let mut l = vec![0.0f32; z.len() * v];
        for (i, &t) in z.iter().enumerate() {
            l[i * v + t as usize] = 5.0;
            l[i * v + (t as usize + 1) % v] = 4.0;
        }
        let mut p = vec![0.9f32; z.len()];
        p[18..].fill(0.2);
        let blank = Canvas::blank(FaceCount::new(3).unwrap());
        assert_eq!(overfull_edge_faces(&z, &p, &[], &blank), [2]);
        commit_edge_valid_faces(&mut z, &l, v, FaceGrammar::new(1), &p, &blank);
        assert_eq!(overfull_edge_faces(&z, &p, &[], &blank), Vec::<usize>::new());
        assert_eq!(&z[..18], &faces[..2].concat()[..], "the confident faces stay");
        let changed = z[18..].iter().zip(&faces[2]).filter(|(a, b)| a != b).count();
        assert_eq!(changed, 1, "{:?}", &z[18..]);
        assert!(FaceGrammar::new(1).accepts(&z[18..]));
    }

    #[test]
    fn the_face_grammar_commits_accepted_faces() {
        let (net, cloud) = setup();
        let grammar = FaceGrammar::new(1);
        let accepted = |t: &TokenSeq| t.as_slice().chunks_exact(TOKENS_PER_FACE).filter(|f| grammar.accepts(f)).count();
        let base = SamplerOptions {
            steps: 3,
            remask_invalid: false,
            face_grammar: false,
            early_stop: false,
            ..Default::default()
        };
        let without = sample_tokens(&net, &cloud, FaceCount::new(12).unwrap(), &base, |_| {}).unwrap();
        let with = SamplerOptions { face_grammar: true, ..base };
        let out = sample_tokens(&net, &cloud, FaceCount::new(12).unwrap(), &with, |_| {}).unwrap();
        assert_eq!(out.len(), 12 * TOKENS_PER_FACE);
        assert!(accepted(&out) > accepted(&without), "{} vs {}", accepted(&out), accepted(&without));
        assert!(accepted(&out) >= 10, "{} of 12 accepted", accepted(&out));
    }

    #[test]
    fn remasking_invalid_faces_respects_the_cap_and_the_step_count() {
        let (net, cloud) = setup();
        let opts = SamplerOptions {
            steps: 5,
            sigma: 0.0,
            temperature: 1.0,
            remask_invalid: true,
            early_stop: false,
            ..Default::default()
        };
        let mut seen = Vec::new();
        let out = sample_tokens(&net, &cloud, FaceCount::new(6).unwrap(), &opts, |r| seen.push(r.masked)).unwrap();
        assert_eq!(out.len(), 54);
        assert_eq!(seen.len(), 5);
        assert_eq!(*seen.last().unwrap(), 0);
        for (k, &m) in seen.iter().enumerate() {
            assert!(m <= (54.0 * (1.0 - kappa((k + 1) as f64 / 5.0))).floor() as usize);
        }
        let again = sample_tokens(&net, &cloud, FaceCount::new(6).unwrap(), &opts, |_| {}).unwrap();
        assert_eq!(out, again, "seeded");
    }

    /// The kept faces of a canvas come back token for token, whatever the sampler, seed and settings,
    /// and the re-masking budget counts only the new positions.
    #[test]
    fn kept_faces_come_back_unchanged() {
        let (net, cloud) = setup();
        let vocab = Vocab::new(net.config().bins).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for seed in 0..6u64 {
            let face =
                |rng: &mut ChaCha8Rng| -> [u32; 9] { std::array::from_fn(|_| rng.random_range(0..vocab.bins())) };
            let kept: Vec<[u32; 9]> = (0..rng.random_range(1..8)).map(|_| face(&mut rng)).collect();
            let keys: Vec<[u32; 9]> = (0..rng.random_range(1..6)).map(|_| face(&mut rng)).collect();
            let canvas = Canvas::place(kept, keys).unwrap();
            let free = 9 * canvas.new_faces();
            for method in [Method::Hybrid, Method::MaskOnly] {
                let opts =
                    SamplerOptions { method, steps: 4, sigma: 1.1, seed, early_stop: false, ..Default::default() };
                let mut seen = Vec::new();
                let out = sample_canvas(&net, &cloud, &canvas, &opts, |r| seen.push(r.masked)).unwrap();
                assert_eq!(out.num_faces(), canvas.faces().get());
                for (slot, got) in canvas.slots().iter().zip(out.faces()) {
                    match slot {
                        Slot::Kept(t) => assert_eq!(got, t, "seed {seed} {method:?}"),
                        Slot::New => assert!(got.iter().all(|&t| vocab.is_coord(t))),
                    }
                }
                for (k, &m) in seen.iter().enumerate() {
                    assert!(m <= (free as f64 * (1.0 - kappa((k + 1) as f64 / 4.0))).floor() as usize, "{seen:?}");
                }
            }
        }
        let canvas = Canvas::place(vec![[1; 9]], vec![[2; 9]]).unwrap();
        let released = SamplerOptions { method: Method::Released, ..Default::default() };
        let e = sample_canvas(&net, &cloud, &canvas, &released, |_| {}).unwrap_err().to_string();
        assert!(e.contains("cannot keep faces"), "{e}");
    }

    #[test]
    fn bad_requests_are_refused() {
        let (net, cloud) = setup();
        let opts = SamplerOptions::default();
        let e = sample_tokens(&net, &cloud, FaceCount::new(21).unwrap(), &opts, |_| {}).err().unwrap().to_string();
        assert!(e.contains("at most 20"), "{e}");
        let e = sample_tokens(&net, &cloud, FaceCount::new(2).unwrap(), &SamplerOptions { steps: 0, ..opts }, |_| {})
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("sampler: steps must be in 1..=10000, got 0"), "{e}");
        for (bad, why) in [
            (SamplerOptions { temperature: -0.5, ..opts }, "temperature must be a finite number ≥ 0, got -0.5"),
            (SamplerOptions { sigma: f64::NAN, ..opts }, "sigma must be a finite number, got NaN"),
            (SamplerOptions { fit: 4.5, ..opts }, "fit must be a number of bins in 0..=4, got 4.5"),
            (SamplerOptions { weld: 9, ..opts }, "weld must be in 0..=8, got 9"),
            (SamplerOptions { candidates: 65, ..opts }, "candidates must be in 1..=64, got 65"),
        ] {
            assert_eq!(bad.check().unwrap_err().to_string(), why);
            let e = sample_tokens(&net, &cloud, FaceCount::new(2).unwrap(), &bad, |_| {}).err().unwrap().to_string();
            assert!(e.contains(why), "{e}");
        }
        assert_eq!(opts.check(), Ok(()));
        let released = SamplerOptions::for_method(Method::Released);
        assert_eq!((released.steps, released.candidates), (200, 1), "the release's defaults");
        assert_eq!(SamplerOptions::for_method(Method::Hybrid), SamplerOptions::default());
        let few = PointCloud::new(cloud.points()[..3].to_vec(), Some(cloud.normals()[..3].to_vec())).unwrap();
        let e = sample_tokens(&net, &few, FaceCount::new(2).unwrap(), &opts, |_| {}).err().unwrap().to_string();
        assert!(e.contains("points"), "{e}");
    }
}
