//! Evaluation (method.md §6): generate for each test mesh with a face-count strategy, measure the
//! output against the ground truth (HD, CD-L1, CD-L2, NC, F1, topology) and summarise.

use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tssr_mesh::metrics::{compute, MetricOptions, Metrics};
use tssr_mesh::shapes::{try_procedural, ShapeOptions};
use tssr_mesh::tokenizer::{detokenize, tokenize, FaceCount, Frame, TokenizerOptions, UpAxis, Vocab};
use tssr_mesh::topology::{topology, TopologyReport};
use tssr_mesh::Mesh;

use crate::data::{derive, scan_folder, test_seed, validation_seed, FolderScan, Split};
use crate::error::{ModelError, Result};
use crate::infer::{Condition, Generation, Model};
use crate::train::trainer::TrainSettings;
use crate::tssr::SamplerOptions;

/// How many faces to ask for (method.md §5; paper Table 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceStrategy {
    /// S1: the ground truth's face count (after tokenization at the model's V).
    S1,
    /// S2: the ground truth's count ± a uniform draw of up to 5% of it (the paper's ±100 at 2,000
    /// faces, scaled to the mesh), clamped to the model's limit.
    S2,
    /// S3: one constant for every mesh (the paper's 2,000).
    S3(usize),
}

impl FaceStrategy {
    /// The strategy's short name (`s1`, `s2`, `s3`).
    pub fn name(self) -> &'static str {
        match self {
            FaceStrategy::S1 => "s1",
            FaceStrategy::S2 => "s2",
            FaceStrategy::S3(_) => "s3",
        }
    }

    fn faces(self, gt: usize, max: usize, rng: &mut impl Rng) -> usize {
        let n = match self {
            FaceStrategy::S1 => gt,
            FaceStrategy::S2 => {
                let spread = (gt as f64 * 0.05).ceil() as i64;
                gt as i64 + rng.random_range(-spread..=spread)
            }
            .max(1) as usize,
            FaceStrategy::S3(n) => n,
        };
        n.clamp(1, max)
    }
}

/// The metrics of `pred` against `gt` for case `i` (seeded by `opts.seed` and `i`), or None where
/// either has no surface to measure (no face, or every face of zero area: collinear vertices).
pub(crate) fn measure(pred: &Mesh, gt: &Mesh, opts: &EvalOptions, i: u64) -> Result<Option<Metrics>> {
    if pred.is_empty() || pred.total_area() <= 0.0 || gt.total_area() <= 0.0 {
        return Ok(None);
    }
    let mo = MetricOptions { points: opts.metric_points, seed: derive(opts.seed, 4, i), ..Default::default() };
    Ok(Some(compute(pred, gt, &mo)?))
}

/// One test mesh.
#[derive(Clone, Debug)]
pub struct Case {
    /// The case's name (in reports and file names).
    pub name: String,
    /// The ground truth, in its file's frame.
    pub mesh: Mesh,
    /// Up axis of the mesh's frame.
    pub up: UpAxis,
}

/// Which held-out procedural shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeldOut {
    /// Test shapes [`test_seed`]`(first..)`: reported metrics, the demo.
    Test {
        /// Index of the first test shape.
        first: u64,
    },
    /// Validation shapes [`validation_seed`]`(0..)`: sampler tuning.
    Validation,
}

/// The shape distribution (families, face range, yaw) and the settings the checkpoint was trained
/// with, or the config's face limit and the generator's defaults for a checkpoint that does not say.
pub fn trained_distribution(model: &Model) -> (ShapeOptions, Option<TrainSettings>) {
    let settings = TrainSettings::of_checkpoint(model.metadata());
    let shapes = match &settings {
        Some(s) => ShapeOptions {
            families: s.data.families.clone(),
            max_faces: s.data.max_faces.min(model.config().max_faces),
            min_faces: s.data.min_faces,
            yaw: s.data.augmentation.yaw,
        },
        None => ShapeOptions { max_faces: model.config().max_faces, ..Default::default() },
    };
    (shapes, settings)
}

/// `n` held-out procedural shapes drawn like training shapes (`shapes` is the run's shape
/// distribution: families, face range, yaw).
pub fn procedural_cases(n: usize, which: HeldOut, shapes: &ShapeOptions) -> Result<Vec<Case>> {
    (0..n as u64)
        .map(|i| {
            let (seed, name) = match which {
                HeldOut::Test { first } => (test_seed(first + i), format!("shape{:03}", first + i)),
                HeldOut::Validation => (validation_seed(i), format!("val{i:03}")),
            };
            let s = try_procedural(seed, shapes)?;
            Ok(Case { name: format!("{name}_{}", s.family.name()), mesh: s.mesh, up: UpAxis::Z })
        })
        .collect()
}

/// The meshes of a folder in `split`'s part with at most `max_faces` faces at `vocab` (z-up meshes
/// are returned with `up` = z; the scan rotates them).
pub fn folder_cases(
    dir: &Path,
    up: UpAxis,
    vocab: Vocab,
    max_faces: usize,
    split: Split,
) -> Result<(Vec<Case>, FolderScan)> {
    let mut scan = scan_folder(dir, up, vocab, max_faces, split)?;
    let cases = std::mem::take(&mut scan.items)
        .into_iter()
        .map(|it| {
            let stem = Path::new(&it.name).with_extension("");
            Case { name: stem.to_string_lossy().replace('/', "_"), mesh: it.mesh, up: UpAxis::Z }
        })
        .collect();
    Ok((cases, scan))
}

/// The measures of one output.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    /// The case's name.
    pub name: String,
    /// Faces of the ground truth after tokenization at the model's V.
    pub gt_faces: usize,
    /// Faces asked of the model (by the face-count strategy).
    pub faces_asked: usize,
    /// Faces left after decoding and welding.
    pub faces_out: usize,
    /// `None` when every face collapsed or has zero area (counted as a failure in the summary).
    pub metrics: Option<Metrics>,
    /// Topology report of the output (method.md §6).
    pub topology: TopologyReport,
    /// Wall time of the generation, seconds.
    pub seconds: f64,
    /// The sampled vertices against the ground truth's on the grid (`None` where not measured).
    #[serde(default)]
    pub grid_offsets: Option<GridOffsets>,
}

/// Where the sampled vertices landed against the ground truth's on the grid (the quality issue's
/// "how often are token errors ±1 bin?"): each distinct vertex of the sampled tokens, by its
/// Chebyshev distance in bins to the nearest ground-truth vertex. A vertex one bin off is what
/// vertex fitting ([`SamplerOptions::fit`]) can repair; one farther off is a wrong vertex.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GridOffsets {
    /// On a ground-truth vertex.
    pub exact: usize,
    /// One bin off on some axis, no more on any.
    pub one_bin: usize,
    /// Two bins or more off.
    pub farther: usize,
}

impl GridOffsets {
    /// Classify the distinct vertices of `sampled` against those of `truth` (token sequences of
    /// the same frame and `vocab`; a vertex with a non-coordinate token, e.g. [MASK], is skipped).
    pub fn of(sampled: &[u32], truth: &[u32], vocab: Vocab) -> GridOffsets {
        let vertices = |tokens: &[u32]| -> std::collections::BTreeSet<[u32; 3]> {
            tokens
                .chunks_exact(3)
                .filter(|v| v.iter().all(|&t| vocab.is_coord(t)))
                .map(|v| [v[0], v[1], v[2]])
                .collect()
        };
        let truth = vertices(truth);
        let mut out = GridOffsets::default();
        for v in vertices(sampled) {
            let nearest = truth.iter().map(|t| (0..3).map(|k| v[k].abs_diff(t[k])).max().unwrap_or(0)).min();
            match nearest {
                Some(0) => out.exact += 1,
                Some(1) => out.one_bin += 1,
                _ => out.farther += 1,
            }
        }
        out
    }

    /// Vertices classified.
    pub fn total(&self) -> usize {
        self.exact + self.one_bin + self.farther
    }
}

impl std::ops::Add for GridOffsets {
    type Output = GridOffsets;
    fn add(self, o: GridOffsets) -> GridOffsets {
        GridOffsets {
            exact: self.exact + o.exact,
            one_bin: self.one_bin + o.one_bin,
            farther: self.farther + o.farther,
        }
    }
}

impl Row {
    /// No degenerate and no non-manifold faces (and not empty).
    pub fn clean(&self) -> bool {
        self.faces_out > 0 && self.topology.degenerate_faces == 0 && self.topology.non_manifold_edges == 0
    }
}

/// Everything about one evaluated case (for renders and files).
pub struct Outcome {
    /// The measures.
    pub row: Row,
    /// The model's input for the case.
    pub condition: Condition,
    /// What the model produced.
    pub generation: Generation,
}

/// Evaluation settings.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct EvalOptions {
    /// How many faces to ask for.
    pub strategy: FaceStrategy,
    /// Sampler settings (its seed is derived per case).
    pub sampler: SamplerOptions,
    /// Seed of the point clouds, the S2 draws and the metric samples; case `i` uses `derive(seed, ·, i)`.
    pub seed: u64,
    /// n: points sampled on each surface for the metrics (method.md §6).
    pub metric_points: usize,
}

/// Generate for `case` (index `i`) and measure.
pub fn evaluate(model: &Model, case: &Case, i: u64, opts: &EvalOptions) -> Result<Outcome> {
    let vocab = Vocab::new(model.config().bins)?;
    let gt_tokens = tokenize(&case.mesh, &TokenizerOptions { vocab, up: case.up, normalize: true })?.tokens;
    if gt_tokens.is_empty() {
        return Err(ModelError::Input(format!("{}: no face survives quantisation", case.name)));
    }
    let gt_faces = gt_tokens.num_faces();
    let mut rng = ChaCha8Rng::seed_from_u64(derive(opts.seed, 1, i));
    let asked = opts.strategy.faces(gt_faces, model.config().max_faces, &mut rng);
    let input = tssr_mesh::io::Input::Mesh(case.mesh.clone());
    let condition = Condition::for_model(&input, case.up, model.config(), derive(opts.seed, 2, i))?;
    let sampler = SamplerOptions { seed: derive(opts.sampler.seed, 3, i), ..opts.sampler };
    let start = Instant::now();
    let generation = model.generate(&condition, FaceCount::new(asked)?, &sampler, |_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    let metrics = measure(&generation.mesh, &case.mesh, opts, i)?;
    let row = Row {
        name: case.name.clone(),
        gt_faces,
        faces_asked: asked,
        faces_out: generation.mesh.num_faces(),
        metrics,
        topology: topology(&generation.mesh),
        seconds,
        grid_offsets: Some(GridOffsets::of(generation.tokens.as_slice(), gt_tokens.as_slice(), vocab)),
    };
    Ok(Outcome { row, condition, generation })
}

/// The quantisation ceiling of `case` at `bins` bins: its own token sequence decoded as a model's
/// output is (welded within `opts.sampler.weld` bins, mapped back onto the input) and measured like
/// one (case `i`'s metric seed): the best a model that emits exactly the ground truth's tokens can
/// score at this V.
pub fn ceiling(bins: u32, case: &Case, i: u64, opts: &EvalOptions) -> Result<Row> {
    let vocab = Vocab::new(bins)?;
    let tokens = tokenize(&case.mesh, &TokenizerOptions { vocab, up: case.up, normalize: true })?.tokens;
    if tokens.is_empty() {
        return Err(ModelError::Input(format!("{}: no face survives quantisation", case.name)));
    }
    let frame = Frame::fit(&case.mesh, case.up)?;
    let unit = detokenize(tokens.as_slice(), vocab, &opts.sampler.decode_options());
    let mesh = frame.mesh_from_unit(&unit)?;
    let metrics = measure(&mesh, &case.mesh, opts, i)?;
    Ok(Row {
        name: case.name.clone(),
        gt_faces: tokens.num_faces(),
        faces_asked: tokens.num_faces(),
        faces_out: mesh.num_faces(),
        metrics,
        topology: topology(&mesh),
        seconds: 0.0,
        grid_offsets: Some(GridOffsets::of(tokens.as_slice(), tokens.as_slice(), vocab)),
    })
}

/// Means and medians over a set of rows.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Rows summarised.
    pub meshes: usize,
    /// Outputs where every face collapsed (no metrics; counted as F1 = NC = 0 in the means and
    /// medians, left out of the distance statistics).
    pub empty: usize,
    /// Means of the metrics over the rows.
    pub mean: Metrics,
    /// Medians of the metrics over the rows.
    pub median: Metrics,
    /// Share of outputs with no degenerate and no non-manifold faces.
    pub clean: f64,
    /// Share of watertight outputs.
    pub watertight: f64,
    /// Median over the rows of the manifold edges whose two faces disagree on the winding
    /// ([`TopologyReport::misoriented_edges`]); summaries stored before it existed read as 0.
    #[serde(default)]
    pub misoriented_edges: f64,
    /// Mean over the rows of faces out / faces asked.
    pub faces_out_over_asked: f64,
    /// Mean generation wall time per mesh, seconds.
    pub seconds_per_mesh: f64,
    /// The rows' [`GridOffsets`] added up (`None` where no row has them).
    #[serde(default)]
    pub grid_offsets: Option<GridOffsets>,
}

fn mean(v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Summarise the rows of an evaluation.
pub fn summarize(rows: &[Row]) -> Summary {
    let n = rows.len().max(1) as f64;
    let ok: Vec<&Metrics> = rows.iter().filter_map(|r| r.metrics.as_ref()).collect();
    let over_ok = |f: fn(&Metrics) -> f64| ok.iter().map(|m| f(m)).collect::<Vec<f64>>();
    // F1 and NC count a collapsed output as 0; distances are only defined for non-empty outputs.
    let with_zeros =
        |f: fn(&Metrics) -> f64| rows.iter().map(|r| r.metrics.as_ref().map_or(0.0, f)).collect::<Vec<f64>>();
    let over = |stat: fn(Vec<f64>) -> f64| Metrics {
        hd: stat(over_ok(|m| m.hd)),
        cd_l1: stat(over_ok(|m| m.cd_l1)),
        cd_l2: stat(over_ok(|m| m.cd_l2)),
        nc: stat(with_zeros(|m| m.nc)),
        f1: stat(with_zeros(|m| m.f1)),
        facing: stat(with_zeros(|m| m.facing)),
    };
    Summary {
        meshes: rows.len(),
        empty: rows.len() - ok.len(),
        mean: over(mean),
        median: over(median),
        clean: rows.iter().filter(|r| r.clean()).count() as f64 / n,
        watertight: rows.iter().filter(|r| r.topology.watertight).count() as f64 / n,
        misoriented_edges: median(rows.iter().map(|r| r.topology.misoriented_edges as f64).collect()),
        faces_out_over_asked: rows.iter().map(|r| r.faces_out as f64 / r.faces_asked as f64).sum::<f64>() / n,
        seconds_per_mesh: rows.iter().map(|r| r.seconds).sum::<f64>() / n,
        grid_offsets: rows.iter().filter_map(|r| r.grid_offsets).reduce(|a, b| a + b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_network;
    use crate::Config;
    use candle_core::Device;

    #[test]
    fn grid_offsets_count_each_distinct_vertex_by_its_bins_to_the_truth() {
        let vocab = Vocab::new(8).unwrap();
        let truth = [0, 0, 0, 4, 4, 4, 0, 4, 0];
        // [0,0,0] exact (twice: counted once), [1,0,0] one bin, [4,5,3] one bin, [7,7,7] farther,
        // and a vertex with [MASK] skipped.
        let m = vocab.mask();
        let sampled = [0, 0, 0, 1, 0, 0, 4, 5, 3, 0, 0, 0, 7, 7, 7, m, 0, 0];
        let g = GridOffsets::of(&sampled, &truth, vocab);
        assert_eq!(g, GridOffsets { exact: 1, one_bin: 2, farther: 1 });
        assert_eq!(GridOffsets::of(&truth, &truth, vocab), GridOffsets { exact: 3, one_bin: 0, farther: 0 });
        assert_eq!(GridOffsets::of(&sampled, &[], vocab).farther, 4, "nothing to be near");
        assert_eq!((g + g).total(), 8);
    }

    #[test]
    fn strategies_ask_for_the_right_counts() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert_eq!(FaceStrategy::S1.faces(40, 100, &mut rng), 40);
        assert_eq!(FaceStrategy::S1.faces(140, 100, &mut rng), 100, "clamped to the model's limit");
        assert_eq!(FaceStrategy::S3(60).faces(10, 100, &mut rng), 60);
        let s2: Vec<usize> = (0..200).map(|_| FaceStrategy::S2.faces(80, 100, &mut rng)).collect();
        assert!(s2.iter().all(|&n| (76..=84).contains(&n)), "{s2:?}");
        assert!(s2.iter().any(|&n| n != 80));
    }

    #[test]
    fn the_ceiling_is_the_ground_truths_own_tokens_and_rises_with_the_bins() {
        let shapes = ShapeOptions { max_faces: 60, ..Default::default() };
        let cases = procedural_cases(4, HeldOut::Validation, &shapes).unwrap();
        let opts = EvalOptions {
            strategy: FaceStrategy::S1,
            sampler: SamplerOptions { weld: 0, ..Default::default() },
            seed: 0,
            metric_points: 2000,
        };
        let f1 = |bins| {
            let rows: Vec<Row> =
                cases.iter().enumerate().map(|(i, c)| ceiling(bins, c, i as u64, &opts).unwrap()).collect();
            summarize(&rows).mean.f1
        };
        let (coarse, fine) = (f1(16), f1(1024));
        assert!(fine > 0.99, "at V = 1024 the quantised GT is the GT: F1 {fine}");
        assert!(coarse < fine, "V = 16 {coarse} vs V = 1024 {fine}");
    }

    #[test]
    fn an_evaluation_measures_every_case_and_summarises() {
        let cfg = Config { max_faces: 40, ..Config::micro() };
        let model = Model::from_network(crate::arch::Network::Tssr(seeded_network(&cfg, 1, &Device::Cpu).unwrap().1));
        let shapes = ShapeOptions { max_faces: 40, ..Default::default() };
        let cases = procedural_cases(3, HeldOut::Test { first: 0 }, &shapes).unwrap();
        assert_eq!(cases.len(), 3);
        let opts = EvalOptions {
            strategy: FaceStrategy::S1,
            sampler: SamplerOptions { steps: 2, ..Default::default() },
            seed: 0,
            metric_points: 500,
        };
        let rows: Vec<Row> =
            cases.iter().enumerate().map(|(i, c)| evaluate(&model, c, i as u64, &opts).unwrap().row).collect();
        for r in &rows {
            assert_eq!(r.faces_asked, r.gt_faces);
            assert!(r.faces_out <= r.faces_asked);
            if r.faces_out == 0 {
                assert!(r.metrics.is_none());
            }
        }
        let s = summarize(&rows);
        assert_eq!(s.meshes, 3);
        assert!((0.0..=1.0).contains(&s.median.f1) && (0.0..=1.0).contains(&s.clean));
        // The summary of a perfect row is perfect.
        let perfect = Row {
            metrics: Some(Metrics { hd: 0.0, cd_l1: 0.0, cd_l2: 0.0, nc: 1.0, f1: 1.0, facing: 1.0 }),
            faces_out: 10,
            faces_asked: 10,
            ..rows[0].clone()
        };
        let s = summarize(&[perfect]);
        assert_eq!((s.median.f1, s.mean.cd_l1, s.empty), (1.0, 0.0, 0));
    }
}
