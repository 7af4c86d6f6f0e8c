//! Point cloud in, mesh out: the whole inference path around the sampler of method.md §5.
//!
//! 1. [`Condition`]: a mesh or a point cloud in the user's frame → the model's input cloud in the
//!    tokenizer's unit frame (the same normalisation as training), remembering the frame.
//! 2. [`Model::generate`]: Algorithm 2 for N faces (or, for the AR baseline, token-by-token decoding
//!    up to [EOS] or N faces) → tokens → detokenize with welding (near-miss vertices merged,
//!    collapsed faces dropped) → the mesh mapped back to the user's frame.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{DType, Device};
use candle_nn::VarBuilder;
use rand::seq::index::sample as sample_indices;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tssr_mesh::fit::{fit_vertices, FitOptions, FitReport};
use tssr_mesh::footprint::Footprint;
use tssr_mesh::io::Input;
use tssr_mesh::orient::{orient_faces_after, OrientReport};
use tssr_mesh::pointcloud::sample_points;
use tssr_mesh::tokenizer::{detokenize, DecodeOptions, FaceCount, Frame, Normalization, TokenSeq, UpAxis, Vocab};
use tssr_mesh::topology::keep_manifold_edges;
use tssr_mesh::{geom, Mesh, PointCloud};

use crate::arch::Network;
use crate::candidates::{best_of, Choice};
use crate::checkpoint;
use crate::config::{Config, RopeSemantics};
use crate::error::{ModelError, Result};
use crate::tssr::sampler::{SamplerOptions, StepReport, Turn};

/// The model's conditioning for one input: its point cloud in the unit frame and the frame that maps
/// the unit frame back onto the input.
#[derive(Clone, Debug)]
pub struct Condition {
    /// The model's input points with normals, in the unit frame.
    pub cloud: PointCloud,
    /// The frame that maps the unit frame back onto the input's.
    pub frame: Frame,
    /// The input seen from above in the unit frame (of the points whose bounding box made the
    /// frame: the mesh's vertices, or every given point), for [`Condition::turned`].
    pub footprint: Footprint,
}

impl Condition {
    /// The condition for what an input file held ([`tssr_mesh::io::read_input`]).
    pub fn from_input(input: &Input, up: UpAxis, points: usize, seed: u64) -> Result<Condition> {
        match input {
            Input::Mesh(m) => Condition::from_mesh(m, up, points, seed),
            Input::Points(c) => Condition::from_points(c, up, points, seed),
        }
    }

    /// The condition `cfg`'s network takes for `input`: tssr's models take `cfg.points` area-uniform
    /// samples; the released encoder takes what the released data pipeline made (official-format.md
    /// §5, "Other facts"): 10000/49152 more random surface samples than it takes, reduced to
    /// `cfg.points` by farthest-point sampling (from point 0: the release's bucket FPS is random).
    pub fn for_model(input: &Input, up: UpAxis, cfg: &Config, seed: u64) -> Result<Condition> {
        if cfg.wiring.context.is_tssr() {
            return Condition::from_input(input, up, cfg.points, seed);
        }
        let n = cfg.points;
        let oversampled = Condition::from_input(input, up, n + (n * 10_000).div_ceil(49_152), seed)?;
        let keep = crate::nn::michelangelo::farthest_point_sampling(oversampled.cloud.points(), n);
        let pick = |v: &[[f32; 3]]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let cloud = PointCloud::new(pick(oversampled.cloud.points()), Some(pick(oversampled.cloud.normals())))?;
        Ok(Condition { cloud, ..oversampled })
    }

    /// Sample `points` area-uniform points (with face normals) from `mesh`, read with up axis `up`.
    /// An empty or zero-area mesh is refused (by the frame fit and the surface sampler).
    pub fn from_mesh(mesh: &Mesh, up: UpAxis, points: usize, seed: u64) -> Result<Condition> {
        let frame = Frame::fit(mesh, up)?;
        let unit = frame.mesh_to_unit(mesh)?;
        // Each vertex once (a face corner list repeats each ~6 times, and the hull sorts its input).
        let mut used = vec![false; unit.num_vertices()];
        unit.faces().iter().flatten().for_each(|&i| used[i as usize] = true);
        let vertices = unit.vertices().iter().zip(used).filter(|&(_, u)| u);
        let footprint = Footprint::of(vertices.map(|(&v, _)| geom::to64(v)));
        Ok(Condition { cloud: sample_points(&unit, points, seed)?, frame, footprint })
    }

    /// Use a point cloud with normals (read with up axis `up`), normalised like a mesh's bounding box
    /// and brought to exactly `points` points: a seeded uniform subset of a bigger cloud (as training
    /// clouds are area-uniform samples), a seeded draw with repeats from a smaller one.
    pub fn from_points(cloud: &PointCloud, up: UpAxis, points: usize, seed: u64) -> Result<Condition> {
        if cloud.is_empty() {
            return Err(ModelError::Input("the point cloud is empty".into()));
        }
        Condition::from_points_in(cloud, Frame::fit_points(cloud.points(), up)?, points, seed)
    }

    /// [`Condition::from_points`] in a given frame (an edit's: fitted to the points and the kept mesh).
    pub fn from_points_in(cloud: &PointCloud, frame: Frame, points: usize, seed: u64) -> Result<Condition> {
        if cloud.is_empty() {
            return Err(ModelError::Input("the point cloud is empty".into()));
        }
        if !cloud.has_normals() {
            return Err(ModelError::Input(
                "the point cloud has no normals (nx ny nz); the model is conditioned on oriented points: \
                 give a mesh instead, or a cloud with normals"
                    .into(),
            ));
        }
        let up = frame.up;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = cloud.len();
        let chosen: Vec<usize> = if n >= points {
            let mut idx = sample_indices(&mut rng, n, points).into_vec();
            idx.sort_unstable();
            idx
        } else {
            use rand::Rng;
            (0..points).map(|k| if k < n { k } else { rng.random_range(0..n) }).collect()
        };
        let p = chosen.iter().map(|&i| geom::to32(frame.to_unit(geom::to64(cloud.points()[i])))).collect();
        // The normalisation is a translation and a uniform scale: normals only change axes.
        let nrm = chosen.iter().map(|&i| up.to_internal_f32(cloud.normals()[i])).collect();
        let footprint = Footprint::of(cloud.points().iter().map(|&q| frame.to_unit(geom::to64(q))));
        Ok(Condition { cloud: PointCloud::new(p, Some(nrm))?, frame, footprint })
    }

    /// The condition turned by `−angle` about the up axis and normalised again as training shapes
    /// are (the turned footprint's bounding box: centre to 0, longest side to 1).
    pub fn turned(&self, angle: f64) -> Result<Turned> {
        let normalization = Normalization::of_box(&self.footprint.turned_box(-angle))?;
        let turn = |v: [f32; 3]| geom::turn_about_z(geom::to64(v), -angle);
        let points = self.cloud.points().iter().map(|&p| geom::to32(normalization.apply(turn(p)))).collect();
        let normals = self.cloud.normals().iter().map(|&n| geom::to32(turn(n))).collect();
        Ok(Turned { cloud: PointCloud::new(points, Some(normals))?, angle, normalization })
    }

    /// The view the candidate runs that turn ([`Turn::turns`]) take: turned square to the footprint
    /// ([`Footprint::smallest_turn`]); `None` when no run turns or the footprint already is square.
    pub fn turned_view(&self, turn: Turn) -> Result<Option<Turned>> {
        let angle = match turn {
            Turn::None => return Ok(None),
            Turn::Footprint | Turn::Alternate => self.footprint.smallest_turn(),
        };
        if angle == 0.0 {
            return Ok(None);
        }
        self.turned(angle).map(Some)
    }
}

/// A [`Condition`]'s cloud turned by `−angle` about the up axis into a unit frame of its own
/// ([`Condition::turned`]).
#[derive(Clone, Debug)]
pub struct Turned {
    /// The model's input points with normals, in the turned unit frame.
    pub cloud: PointCloud,
    /// The turn (radians, counter-clockwise about the up axis) that maps the turned frame's axes
    /// back onto the condition's.
    pub angle: f64,
    /// The turned frame's normalisation (of the turned points in the condition's unit frame).
    pub normalization: Normalization,
}

impl Turned {
    /// A mesh in the turned unit frame, in the condition's unit frame.
    pub fn back(&self, mesh: &Mesh) -> Result<Mesh> {
        Ok(mesh
            .map_vertices(|q| geom::to32(geom::turn_about_z(self.normalization.invert(geom::to64(q)), self.angle)))?)
    }
}

/// What [`Model::generate`] produced.
#[derive(Clone, Debug)]
pub struct Generation {
    /// The faces asked for.
    pub asked: FaceCount,
    /// The sampler's tokens: 9N for TSSR, up to 9N for the AR baseline (it may stop at [EOS]).
    pub tokens: TokenSeq,
    /// The decoded (welded) mesh in the unit frame, z up (for a run that saw the input turned,
    /// [`SamplerOptions::turn`], turned back: then off the decoder's grid).
    pub unit: Mesh,
    /// Faces dropped after decoding to keep every edge to at most two faces (with
    /// [`SamplerOptions::manifold`]).
    pub non_manifold_dropped: usize,
    /// What fitting the vertices to the input points did (with [`SamplerOptions::fit`]).
    pub fit: Option<FitReport>,
    /// What orienting the faces did (with [`SamplerOptions::orient`]).
    pub orient: Option<OrientReport>,
    /// Which candidate was kept and how close each came (with [`SamplerOptions::candidates`] > 1).
    pub choice: Option<Choice>,
    /// The turn about the up axis (radians) the kept run saw the input at ([`SamplerOptions::turn`]):
    /// 0 for the input as given. The tokens are in that turned frame.
    pub turn: f64,
    /// The same mesh in the input's frame.
    pub mesh: Mesh,
}

impl Generation {
    /// Faces asked for (TSSR always emits exactly this many).
    pub fn faces_asked(&self) -> usize {
        self.asked.get()
    }
}

/// A network ready for inference (TSSR or the AR baseline), with the checkpoint's metadata.
pub struct Model {
    net: Network,
    metadata: BTreeMap<String, String>,
}

impl Model {
    /// Load the weights of a checkpoint (an inference checkpoint or a training one, whose optimiser
    /// state is ignored), checking every name and shape against its config; or of the authors'
    /// released checkpoint folder ([`Model::load_official`] with the rotation semantics).
    pub fn load(path: &Path, device: &Device) -> Result<Model> {
        if path.is_dir() {
            return Model::load_official(path, RopeSemantics::Rotation, device);
        }
        let loaded = checkpoint::load_weights(path, device)?;
        let net = Network::new(&loaded.config, VarBuilder::from_varmap(&loaded.varmap, DType::F32, device))?;
        Ok(Model { net, metadata: loaded.metadata })
    }

    /// The authors' released checkpoint folder (`meshtron_net/`, `point_encoder/`, `tokenizer/`) on
    /// tssr's network under the released wiring, with RoPE `semantics` (official-format.md §7.1).
    pub fn load_official(dir: &Path, semantics: RopeSemantics, device: &Device) -> Result<Model> {
        let off = crate::official::read(dir, semantics, device)?;
        let vb = VarBuilder::from_tensors(off.tensors.into_iter().collect(), DType::F32, device);
        let net = Network::new(&off.config, vb)?;
        let metadata = BTreeMap::from([("imported_from".to_string(), dir.display().to_string())]);
        Ok(Model { net, metadata })
    }

    /// A model of a network and its checkpoint's metadata.
    pub(crate) fn from_parts(net: Network, metadata: BTreeMap<String, String>) -> Model {
        Model { net, metadata }
    }

    /// A model of a network in memory (no metadata).
    pub fn from_network(net: Network) -> Model {
        Model { net, metadata: BTreeMap::new() }
    }

    /// The network's config.
    pub fn config(&self) -> &Config {
        self.net.config()
    }
    /// The network.
    pub fn network(&self) -> &Network {
        &self.net
    }
    /// The checkpoint's metadata besides its config (empty for a network in memory).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The training step the checkpoint was saved at, when it says.
    pub fn trained_steps(&self) -> Option<u64> {
        checkpoint::trained_step(&self.metadata)
    }

    /// Check a request before any work: face count within the config's limit.
    pub fn check_faces(&self, faces: FaceCount) -> Result<()> {
        self.config().check_faces(faces.get())
    }

    /// How many [`StepReport`]s [`Model::generate`] and the edits give for `opts` (at most): the
    /// network's per run ([`Network::step_reports`]) times the candidates.
    pub fn step_reports(&self, opts: &SamplerOptions) -> usize {
        self.net.step_reports(opts) * opts.candidates.max(1)
    }

    /// Algorithm 2 for `faces` faces on `cond` (the AR baseline: decoding until [EOS] or `faces`
    /// faces, with `opts`' temperature and seed), decoded with vertices welded within `opts.weld`
    /// bins, then (with `opts.manifold`, `opts.fit`, `opts.orient`) filtered, fitted to `cond`'s
    /// points and oriented; with `opts.candidates` > 1, the run of that many whose mesh is closest
    /// to `cond`'s points (the [`Choice`] says which).
    pub fn generate(
        &self,
        cond: &Condition,
        faces: FaceCount,
        opts: &SamplerOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Generation> {
        self.check_faces(faces)?;
        let each = self.net.step_reports(opts);
        let turned = cond.turned_view(opts.turn)?;
        let once = |k: usize, o: &SamplerOptions, hook: &mut dyn FnMut(&StepReport<'_>)| {
            let view = turned.as_ref().filter(|_| opts.turn.turns(k));
            self.generate_once(cond, view, faces, o, hook)
        };
        let (generation, choice) = best_of(opts, each, &cond.cloud, on_step, once, |g: &Generation| &g.unit)?;
        if !opts.orient {
            return Ok(Generation { choice, ..generation });
        }
        // Orienting moves no vertex, so it comes after the choice (which samples the surfaces).
        let (unit, mesh, orient) = orient_after_choice(&generation.unit, &generation.mesh, &cond.cloud, 0)?;
        Ok(Generation { unit, mesh, orient: Some(orient), choice, ..generation })
    }

    /// One run of [`Model::generate`] with `opts`' own seed, on `cond` as given or on its `turned`
    /// view (the mesh then turned back), not yet oriented.
    fn generate_once(
        &self,
        cond: &Condition,
        turned: Option<&Turned>,
        faces: FaceCount,
        opts: &SamplerOptions,
        on_step: impl FnMut(&StepReport<'_>),
    ) -> Result<Generation> {
        let cloud = turned.map_or(&cond.cloud, |t| &t.cloud);
        let tokens = self.net.sample_tokens(cloud, faces, opts, on_step)?;
        let decoded = self.decode(tokens.as_slice(), opts.decode_options());
        let (unit, non_manifold_dropped) = match opts.manifold {
            true => keep_manifold_edges(&decoded),
            false => (decoded, 0),
        };
        let (unit, fit) = match opts.fit > 0.0 {
            true => {
                let fit = FitOptions::for_bins(self.config().bins, opts.fit);
                let (fitted, report) = fit_vertices(&unit, cloud, &fit);
                (fitted, Some(report))
            }
            false => (unit, None),
        };
        let (unit, turn) = match turned {
            Some(t) => (t.back(&unit)?, t.angle),
            None => (unit, 0.0),
        };
        let mesh = cond.frame.mesh_from_unit(&unit)?;
        Ok(Generation { asked: faces, tokens, unit, non_manifold_dropped, fit, orient: None, choice: None, turn, mesh })
    }

    /// Detokenize any ids (e.g. an intermediate step with [MASK] left: those faces are dropped).
    pub fn decode(&self, tokens: &[u32], opts: DecodeOptions) -> Mesh {
        let vocab = Vocab::new(self.config().bins).expect("a loaded config has a valid vocabulary");
        detokenize(tokens, vocab, &opts)
    }
}

/// The faces of `unit` after the first `fixed` wound to face `cloud` ([`orient_faces_after`]), and
/// `mesh` (the same mesh in the input's frame) with the same faces: orienting moves no vertex.
pub(crate) fn orient_after_choice(
    unit: &Mesh,
    mesh: &Mesh,
    cloud: &PointCloud,
    fixed: usize,
) -> Result<(Mesh, Mesh, OrientReport)> {
    let (unit, report) = orient_faces_after(unit, cloud, fixed);
    let mesh = Mesh::new(mesh.vertices().to_vec(), unit.faces().to_vec())?;
    Ok((unit, mesh, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::init::seeded_network;
    use crate::Config;

    fn model() -> Model {
        let cfg = Config { max_faces: 12, ..Config::micro() };
        Model::from_network(Network::Tssr(seeded_network(&cfg, 3, &Device::Cpu).unwrap().1))
    }

    #[test]
    fn a_mesh_input_gives_exactly_n_faces_mapped_back_to_its_frame() {
        let m = model();
        // A box far from the origin, y up, 10 units tall: the output must land on it.
        let shape = tssr_mesh::shapes::procedural(4, &Default::default()).mesh;
        let input = shape.map_vertices(|[x, y, z]| [100.0 + 10.0 * x, 10.0 * z - 50.0, 10.0 * y]).unwrap();
        let cond = Condition::from_mesh(&input, UpAxis::Y, m.config().points, 1).unwrap();
        assert_eq!(cond.cloud.len(), m.config().points);
        // Every candidate as given (a turned one fills its own turned cube: the test below).
        let opts = SamplerOptions { steps: 3, turn: Turn::None, ..Default::default() };
        let g = m.generate(&cond, FaceCount::new(7).unwrap(), &opts, |_| {}).unwrap();
        assert_eq!(g.tokens.len(), 63);
        assert_eq!(g.faces_asked(), 7);
        assert!(g.mesh.num_faces() <= 7);
        // The unit cube [-0.5, 0.5]³ maps onto the cube around the input's box centre with its
        // longest side: every output vertex lies in it.
        let ib = input.bbox();
        let (c, half) = (ib.center(), 0.5 * ib.longest_side() * (1.0 + 1e-4));
        for v in g.mesh.vertices() {
            assert!((0..3).all(|a| (v[a] as f64 - c[a]).abs() <= half), "{v:?} outside the cube of {ib:?}");
        }
        let ob = g.unit.bbox();
        assert!(ob.max.iter().all(|&c| c <= 0.5 + 1e-6));
    }

    /// The condition of procedural shape `shape` (z up), its points drawn with `seed`.
    fn procedural_condition(m: &Model, shape: u64, seed: u64) -> Condition {
        let mesh = tssr_mesh::shapes::procedural(shape, &Default::default()).mesh;
        Condition::from_mesh(&mesh, UpAxis::Z, m.config().points, seed).unwrap()
    }

    #[test]
    fn fitting_moves_vertices_within_the_shift_and_keeps_the_faces() {
        let m = model();
        let cond = procedural_condition(&m, 5, 2);
        let faces = FaceCount::new(12).unwrap();
        let grid = SamplerOptions { steps: 3, weld: 0, fit: 0.0, candidates: 1, ..Default::default() };
        let on_grid = m.generate(&cond, faces, &grid, |_| {}).unwrap();
        assert!(on_grid.fit.is_none());
        let fitted = m.generate(&cond, faces, &SamplerOptions { fit: 1.5, ..grid }, |_| {}).unwrap();
        assert_eq!(fitted.tokens, on_grid.tokens, "fitting happens after sampling");
        assert_eq!(fitted.unit.faces(), on_grid.unit.faces());
        let bin = 1.0 / f64::from(m.config().bins);
        for (a, b) in fitted.unit.vertices().iter().zip(on_grid.unit.vertices()) {
            assert!((0..3).all(|k| f64::from((a[k] - b[k]).abs()) <= 1.5 * bin + 1e-6), "{a:?} from {b:?}");
        }
        let report = fitted.fit.expect("a fit report");
        assert!(report.largest_move <= 1.5 * bin * 3f64.sqrt() + 1e-6, "{report:?}");
    }

    #[test]
    fn orienting_rewinds_faces_and_moves_nothing() {
        let m = model();
        let cond = procedural_condition(&m, 7, 3);
        let faces = FaceCount::new(12).unwrap();
        let raw = SamplerOptions { steps: 3, orient: false, candidates: 1, ..Default::default() };
        let as_decoded = m.generate(&cond, faces, &raw, |_| {}).unwrap();
        assert!(as_decoded.orient.is_none());
        let oriented = m.generate(&cond, faces, &SamplerOptions { orient: true, ..raw }, |_| {}).unwrap();
        let report = oriented.orient.expect("an orient report");
        assert_eq!(oriented.tokens, as_decoded.tokens, "orienting happens after sampling");
        assert_eq!(oriented.unit.vertices(), as_decoded.unit.vertices());
        assert_eq!(oriented.mesh.vertices(), as_decoded.mesh.vertices());
        // The same faces, each with its corners in the same cyclic or reversed order.
        let turned = oriented.unit.faces().iter().zip(as_decoded.unit.faces()).filter(|(a, b)| a != b).count();
        for (a, b) in oriented.unit.faces().iter().zip(as_decoded.unit.faces()) {
            assert!(a == b || *a == [b[0], b[2], b[1]], "{a:?} from {b:?}");
        }
        assert_eq!(report.faces_turned, turned);
        let before = tssr_mesh::topology::topology(&as_decoded.unit).misoriented_edges;
        let after = tssr_mesh::topology::topology(&oriented.mesh).misoriented_edges;
        assert_eq!((report.misoriented_before, report.misoriented_after), (before, after));
        assert!(after <= before, "{report:?}");
    }

    #[test]
    fn candidates_keep_the_run_closest_to_the_input() {
        let m = model();
        let cond = procedural_condition(&m, 6, 2);
        let faces = FaceCount::new(10).unwrap();
        let one = SamplerOptions { steps: 2, seed: 5, candidates: 1, turn: Turn::None, ..Default::default() };
        let four = SamplerOptions { candidates: 4, ..one };
        let mut reports = 0;
        let best = m.generate(&cond, faces, &four, |_| reports += 1).unwrap();
        assert!(reports <= m.step_reports(&four) && m.step_reports(&four) == 4 * m.step_reports(&one));
        let choice = best.choice.clone().expect("a choice");
        assert_eq!(choice.distances.len(), 4);
        let runs: Vec<Generation> = (0..4)
            .map(|k| {
                let o = SamplerOptions { seed: crate::candidates::candidate_seed(5, k), ..one };
                m.generate(&cond, faces, &o, |_| {}).unwrap()
            })
            .collect();
        // The kept run is candidate `kept` exactly, and no candidate is closer.
        assert_eq!(best.tokens, runs[choice.kept].tokens);
        assert_eq!(best.mesh, runs[choice.kept].mesh);
        assert!(choice.distances.iter().all(|&d| d >= choice.distances[choice.kept]));
        // Candidate 0 is the one-run answer.
        assert_eq!(runs[0].tokens, m.generate(&cond, faces, &one, |_| {}).unwrap().tokens);
        let e = m.generate(&cond, faces, &SamplerOptions { candidates: 0, ..one }, |_| {}).unwrap_err();
        assert!(e.to_string().contains("candidates must be in 1..=64, got 0"), "{e}");
    }

    /// A box turned by `yaw` about z, with its points drawn with `seed`.
    fn turned_box_condition(m: &Model, yaw: f64, seed: u64) -> Condition {
        use tssr_mesh::shapes::{procedural, Family, ShapeOptions, Yaw};
        let opts = ShapeOptions { families: vec![Family::Box], yaw: Yaw::None, ..Default::default() };
        let shape = procedural(1, &opts).mesh;
        let turned = shape.map_vertices(|v| geom::to32(geom::turn_about_z(geom::to64(v), yaw))).unwrap();
        Condition::from_mesh(&turned, UpAxis::Z, m.config().points, seed).unwrap()
    }

    #[test]
    fn a_turned_view_is_square_to_its_footprint_and_turns_back_exactly() {
        let m = model();
        let cond = turned_box_condition(&m, 0.5, 4);
        let angle = cond.footprint.smallest_turn();
        assert!((angle - 0.5).abs() < 1e-4, "{angle}");
        let view = cond.turned(angle).unwrap();
        // The turned box is normalised as a training shape's: centre to 0, longest side 1, and the
        // cloud lies in it.
        let turned_box = cond.footprint.turned_box(-angle);
        let unit_box = geom::Aabb::from_points([turned_box.min, turned_box.max].map(|c| view.normalization.apply(c)));
        assert!((unit_box.longest_side() - 1.0).abs() < 1e-9 && unit_box.center().iter().all(|c| c.abs() < 1e-9));
        assert!(view.cloud.points().iter().flatten().all(|c| c.abs() <= 0.5 + 1e-5));
        // Normals turn with the points and stay unit length.
        for (n, n0) in view.cloud.normals().iter().zip(cond.cloud.normals()) {
            assert!((geom::norm(geom::to64(*n)) - geom::norm(geom::to64(*n0))).abs() < 1e-6);
            assert!((n[2] - n0[2]).abs() < 1e-6);
        }
        // `back` maps the turned frame onto the condition's unit frame.
        let tri = Mesh::new(view.cloud.points()[..3].to_vec(), vec![[0, 1, 2]]).unwrap();
        let back = view.back(&tri).unwrap();
        for (a, b) in back.vertices().iter().zip(&cond.cloud.points()[..3]) {
            assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-5), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn turned_runs_land_on_the_input_and_alternate_runs_are_both_kinds() {
        let m = model();
        let faces = FaceCount::new(10).unwrap();
        let cond = turned_box_condition(&m, 0.5, 4);
        let plain = SamplerOptions { steps: 2, seed: 3, candidates: 1, ..Default::default() };
        let turned = SamplerOptions { turn: Turn::Footprint, ..plain };
        let as_given = m.generate(&cond, faces, &plain, |_| {}).unwrap();
        let g = m.generate(&cond, faces, &turned, |_| {}).unwrap();
        assert_eq!(as_given.turn, 0.0);
        assert!((g.turn - 0.5).abs() < 1e-4, "{}", g.turn);
        assert_eq!(g.tokens.len(), 90);
        // `unit` is the mesh in the condition's unit frame, turned back from the turned frame's unit
        // cube (which it fills, up to the vertex fit), and `mesh` the same in the input's frame.
        let view = cond.turned(g.turn).unwrap();
        let slack = plain.fit / f64::from(m.config().bins) + 1e-5;
        for &v in g.unit.vertices() {
            let q = view.normalization.apply(geom::turn_about_z(geom::to64(v), -g.turn));
            assert!(q.iter().all(|c| c.abs() <= 0.5 + slack), "{v:?} → {q:?}");
        }
        assert_eq!(g.mesh, cond.frame.mesh_from_unit(&g.unit).unwrap());
        // Alternating: candidate 0 is the plain run, candidate 1 the turned run with its own seed.
        let alt = SamplerOptions { turn: Turn::Alternate, candidates: 2, ..plain };
        let best = m.generate(&cond, faces, &alt, |_| {}).unwrap();
        let second = SamplerOptions { seed: crate::candidates::candidate_seed(3, 1), ..turned };
        let runs = [as_given, m.generate(&cond, faces, &second, |_| {}).unwrap()];
        let kept = best.choice.as_ref().expect("a choice").kept;
        assert_eq!(best.tokens, runs[kept].tokens);
        assert_eq!(best.turn, runs[kept].turn);
        // A footprint already square to the axes turns nothing: the same run as given.
        let square = turned_box_condition(&m, 0.0, 4);
        let a = m.generate(&square, faces, &plain, |_| {}).unwrap();
        let b = m.generate(&square, faces, &turned, |_| {}).unwrap();
        assert_eq!((a.tokens, a.mesh, b.turn), (b.tokens, b.mesh, 0.0));
    }

    #[test]
    fn point_inputs_are_resampled_to_the_model_size_and_need_normals() {
        let m = model();
        let p = m.config().points;
        let shape = tssr_mesh::shapes::procedural(2, &Default::default()).mesh;
        for n in [p / 3, p * 3] {
            let cloud = sample_points(&shape, n, 9).unwrap();
            let cond = Condition::from_points(&cloud, UpAxis::Z, p, 0).unwrap();
            assert_eq!(cond.cloud.len(), p);
            let b = tssr_mesh::geom::Aabb::from_points(cond.cloud.points().iter().map(|&q| geom::to64(q)));
            // Normalised by the box of all the given points: a subset spans at most the unit cube,
            // all of them exactly.
            let longest = b.longest_side();
            assert!(longest <= 1.0 + 1e-5, "{longest}");
            if n < p {
                assert!((longest - 1.0).abs() < 1e-5, "normalised to the unit box: {longest}");
            }
        }
        let bare = PointCloud::new(vec![[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], None).unwrap();
        let e = Condition::from_points(&bare, UpAxis::Z, p, 0).unwrap_err().to_string();
        assert!(e.contains("no normals"), "{e}");
        let e = Condition::from_points(&PointCloud::default(), UpAxis::Z, p, 0).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
    }

    /// The released encoder's input: oversampled, reduced by FPS to its point count, which spreads
    /// the points more evenly than the same number of area-uniform samples.
    #[test]
    fn released_conditions_are_farthest_point_subsets() {
        let mut cfg = Config { points: 128, ..Config::micro() };
        cfg.wiring.context = crate::config::ContextKind::Released {
            encoder: crate::nn::michelangelo::MichelangeloConfig::default(),
            time_freq_dim: 8,
        };
        let shape = tssr_mesh::shapes::procedural(3, &Default::default()).mesh;
        let input = Input::Mesh(shape.clone());
        let fps = Condition::for_model(&input, UpAxis::Z, &cfg, 4).unwrap();
        assert_eq!(fps.cloud.len(), 128);
        assert_eq!(Condition::for_model(&input, UpAxis::Z, &cfg, 4).unwrap().cloud.points(), fps.cloud.points());
        let uniform = Condition::from_mesh(&shape, UpAxis::Z, 128, 4).unwrap();
        let spacing = |c: &PointCloud| {
            let p = c.points();
            (0..p.len())
                .map(|i| {
                    (0..p.len())
                        .filter(|&j| j != i)
                        .map(|j| (0..3).map(|a| ((p[i][a] - p[j][a]) as f64).powi(2)).sum::<f64>())
                        .fold(f64::MAX, f64::min)
                })
                .fold(f64::MAX, f64::min)
        };
        assert!(spacing(&fps.cloud) > spacing(&uniform.cloud), "FPS spreads the points");
    }

    #[test]
    fn too_many_faces_is_refused_before_sampling() {
        let m = model();
        let shape = tssr_mesh::shapes::procedural(1, &Default::default()).mesh;
        let cond = Condition::from_mesh(&shape, UpAxis::Z, m.config().points, 1).unwrap();
        let e = m.generate(&cond, FaceCount::new(13).unwrap(), &SamplerOptions::default(), |_| {}).unwrap_err();
        assert!(e.to_string().contains("at most 12"), "{e}");
    }
}
