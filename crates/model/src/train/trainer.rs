//! A training run (method.md §4, Algorithm 1 over the data stream): the network, the optimiser, the
//! data stream and the step counter, with checkpoints that hold all of it, so a resumed run continues
//! bit-identically — the batch of a step and its noise are functions of `(seed, step)`, and the
//! weights and AdamW moments are saved exactly.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::Device;
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tssr_mesh::tokenizer::Vocab;

use crate::arch::Network;
use crate::checkpoint::{self, trained_step, varmap_tensors, STEP_KEY};
use crate::config::Config;
use crate::data::{derive, validation_seed, DataOptions, Dataset, FolderScan, Item, Source};
use crate::error::{ModelError, Result};
use crate::nn::init::seeded;
use crate::train::batch::Batch;
use crate::train::loss::{StepLosses, Validation};
use crate::train::optim::{AdamW, AdamWConfig, Cooldown};
use crate::train::schedule::Schedule;
use crate::tssr::TrainOptions;

use crate::data::{TAG_INIT, TAG_NOISE, TAG_VALIDATION};

/// Metadata keys of a training checkpoint.
const KEY_SETTINGS: &str = "train_settings";
const KEY_WALL: &str = "train_wall_s";
const KEY_SCHEDULE: &str = "train_schedule";

/// Everything that decides a run besides the network config (stored in every checkpoint).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// Seed from which the initial weights, the batches, the noise and the validation shapes derive.
    pub seed: u64,
    /// The data stream.
    pub data: DataOptions,
    /// The optimiser and its learning-rate schedule.
    pub optim: AdamWConfig,
    /// Which losses a step uses (the ablation switches).
    pub losses: TrainOptions,
    /// Held-out validation shapes scored by [`Trainer::validate`].
    pub validation_items: usize,
}

impl TrainSettings {
    /// The settings a checkpoint was trained with, when its metadata holds them.
    pub fn of_checkpoint(metadata: &BTreeMap<String, String>) -> Option<TrainSettings> {
        serde_json::from_str(metadata.get(KEY_SETTINGS)?).ok()
    }

    /// The run's first `n` held-out validation items: the procedural shapes of [`validation_seed`],
    /// augmented and sampled with the run's draws, at the run's face limit (what
    /// [`Trainer::validation`] scores; `tssr validate` rebuilds them from a checkpoint).
    pub fn validation_items(&self, config: &Config, n: usize) -> Result<Vec<Item>> {
        let procedural = DataOptions { sources: vec![Source::Procedural], ..self.data.clone() };
        let (data, _) = Dataset::new(procedural, self.seed, Vocab::new(config.bins)?, config.points)?;
        (0..n as u64)
            .map(|i| data.shape_item(validation_seed(i), derive(self.seed, TAG_VALIDATION, i), self.data.max_faces))
            .collect()
    }
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            seed: 0,
            data: DataOptions::default(),
            optim: AdamWConfig { lr: 1e-4, warmup: 500, ..Default::default() },
            losses: TrainOptions::default(),
            validation_items: 16,
        }
    }
}

/// A run in memory.
pub struct Trainer {
    config: Config,
    settings: TrainSettings,
    varmap: VarMap,
    net: Network,
    opt: AdamW,
    data: Dataset,
    scans: Vec<(PathBuf, FolderScan)>,
    validation: Vec<Item>,
    device: Device,
    /// Training wall time of earlier sessions of this run, seconds.
    wall_before: f64,
    /// Where the run stops and what it writes (stored in every checkpoint).
    schedule: Schedule,
}

impl Trainer {
    /// A fresh run: weights drawn from the seed.
    pub fn new(config: Config, settings: TrainSettings, device: &Device) -> Result<Trainer> {
        config.validate()?;
        check_face_limit(&config, &settings)?;
        let (varmap, net) = seeded(&config, derive(settings.seed, TAG_INIT, 0), device, Network::new)?;
        Trainer::assemble(config, settings, varmap, net, device, 0.0)
    }

    /// A new run whose weights start from checkpoint `init` (fine-tuning: a fresh optimiser, step 0);
    /// weights the checkpoint lacks (e.g. layers its config did not have) are drawn from the seed.
    /// Returns the run and the names of those new weights.
    pub fn init_from(
        config: Config,
        settings: TrainSettings,
        init: &Path,
        device: &Device,
    ) -> Result<(Trainer, Vec<String>)> {
        config.validate()?;
        check_face_limit(&config, &settings)?;
        let (prefilled, new) = checkpoint::load_for_fine_tuning(init, &config, device)?;
        let seed = derive(settings.seed, TAG_INIT, 0);
        let (varmap, net) = crate::nn::init::seeded_onto(prefilled, &config, seed, device, Network::new)?;
        Ok((Trainer::assemble(config, settings, varmap, net, device, 0.0)?, new))
    }

    fn assemble(
        config: Config,
        settings: TrainSettings,
        varmap: VarMap,
        net: Network,
        device: &Device,
        wall_before: f64,
    ) -> Result<Trainer> {
        if !config.wiring.context.is_tssr() {
            // The data pipeline feeds tssr's frame and a point count per item; the released encoder
            // wants the [−0.95, 0.95] frame and a posterior sample, which training does not do yet.
            return Err(crate::error::ModelError::Config(
                "training the released network (its Michelangelo context) is not supported: it runs for \
                 inference only"
                    .into(),
            ));
        }
        settings.losses.validate()?;
        let vocab = Vocab::new(config.bins)?;
        let (data, scans) = Dataset::new(settings.data.clone(), settings.seed, vocab, config.points)?;
        let opt = AdamW::new(&varmap, settings.optim)?;
        let validation = settings.validation_items(&config, settings.validation_items)?;
        let device = device.clone();
        let schedule = Schedule::default();
        Ok(Trainer { config, settings, varmap, net, opt, data, scans, validation, device, wall_before, schedule })
    }

    /// Continue the run saved at `path` (weights, optimiser state, step, settings, schedule; a
    /// checkpoint written before schedules were stored resumes with [`Schedule::default`]).
    pub fn resume(path: &Path, device: &Device) -> Result<Trainer> {
        let loaded = checkpoint::load(path, device, &[AdamW::PREFIX])?;
        let bad = |p: String| ModelError::Checkpoint { path: path.display().to_string(), problem: p };
        let settings: TrainSettings = serde_json::from_str(
            loaded
                .metadata
                .get(KEY_SETTINGS)
                .ok_or_else(|| bad("no training settings: not a training checkpoint".into()))?,
        )
        .map_err(|e| bad(format!("training settings: {e}")))?;
        let step = trained_step(&loaded.metadata).ok_or_else(|| bad("no step in the metadata".into()))?;
        let wall: f64 = loaded.metadata.get(KEY_WALL).and_then(|s| s.parse().ok()).unwrap_or(0.0);
        let net = Network::new(
            &loaded.config,
            candle_nn::VarBuilder::from_varmap(&loaded.varmap, candle_core::DType::F32, device),
        )?;
        let schedule = match loaded.metadata.get(KEY_SCHEDULE) {
            Some(s) => Some(serde_json::from_str(s).map_err(|e| bad(format!("training schedule: {e}")))?),
            None => None,
        };
        let mut t = Trainer::assemble(loaded.config, settings, loaded.varmap, net, device, wall)?;
        t.opt.load_state(&loaded.extra, step).map_err(|e| bad(e.to_string()))?;
        if let Some(s) = schedule {
            t.schedule = s;
        }
        Ok(t)
    }

    /// The network's config.
    pub fn config(&self) -> &Config {
        &self.config
    }
    /// The run's settings.
    pub fn settings(&self) -> &TrainSettings {
        &self.settings
    }
    /// The network being trained.
    pub fn net(&self) -> &Network {
        &self.net
    }
    /// The trained variables, by name.
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }
    /// Folder scans (for the log).
    pub fn scans(&self) -> &[(PathBuf, FolderScan)] {
        &self.scans
    }
    /// Steps completed.
    pub fn step_count(&self) -> u64 {
        self.opt.steps()
    }
    /// The face limit of the next step.
    pub fn face_limit(&self) -> usize {
        self.data.face_limit(self.step_count())
    }
    /// Training wall time of earlier sessions (seconds), as stored in the checkpoint resumed from.
    pub fn wall_before(&self) -> f64 {
        self.wall_before
    }

    /// One step of Algorithm 1 on the stream's batch for the current step.
    pub fn step(&mut self) -> Result<StepLosses> {
        let step = self.step_count();
        let vocab = Vocab::new(self.config.bins)?;
        let items = self.data.batch(step)?;
        let pairs: Vec<_> = items.iter().map(|i| (&i.tokens, &i.cloud)).collect();
        let batch = Batch::new(&pairs, vocab, &self.device)?;
        let mut rng = ChaCha8Rng::seed_from_u64(derive(self.settings.seed, TAG_NOISE, step));
        self.net.train_step(&batch, &mut self.opt, &self.settings.losses, &mut rng)
    }

    /// Set (or change) the learning-rate cool-down; it is stored with the settings, so later resumes
    /// keep it. The only setting a resumed run may change: it does not alter the steps before it.
    pub fn set_cooldown(&mut self, cooldown: Option<Cooldown>) {
        self.settings.optim.cooldown = cooldown;
        self.opt.set_cooldown(cooldown);
    }

    /// Sculptor masked-token loss and accuracy on the held-out validation shapes, at t ∈ {¼, ½, ¾}
    /// with fixed masks (TSSR), or their next-token loss and accuracy (AR); no gradient, no update.
    pub fn validation(&self) -> Result<Validation> {
        self.net.validation(&self.validation, self.settings.seed, &self.device)
    }

    /// Save the run (weights, optimiser moments, step, settings, wall time so far) atomically.
    pub fn save(&self, path: &Path, wall_this_session: f64) -> Result<()> {
        let mut tensors = varmap_tensors(&self.varmap);
        tensors.extend(self.opt.state_tensors());
        checkpoint::save(path, &self.config, &tensors, &self.metadata(wall_this_session))
    }

    /// Save the weights alone (an inference checkpoint, a third the size of a training one).
    pub fn save_weights(&self, path: &Path, wall_this_session: f64) -> Result<()> {
        checkpoint::save(path, &self.config, &varmap_tensors(&self.varmap), &self.metadata(wall_this_session))
    }

    /// The run's schedule (stored in every checkpoint, kept by a resume).
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Set the schedule (checked); the next checkpoint stores it.
    pub fn set_schedule(&mut self, schedule: Schedule) -> Result<()> {
        schedule.validate()?;
        self.schedule = schedule;
        Ok(())
    }

    /// The metadata of both kinds of checkpoint: step, settings, schedule, training wall time so far.
    fn metadata(&self, wall_this_session: f64) -> BTreeMap<String, String> {
        BTreeMap::from([
            (STEP_KEY.to_string(), self.step_count().to_string()),
            (KEY_SETTINGS.to_string(), serde_json::to_string(&self.settings).expect("settings serialise")),
            (KEY_SCHEDULE.to_string(), serde_json::to_string(&self.schedule).expect("schedule serialises")),
            (KEY_WALL.to_string(), format!("{:.3}", self.wall_before + wall_this_session)),
        ])
    }
}

fn check_face_limit(config: &Config, settings: &TrainSettings) -> Result<()> {
    if settings.data.max_faces > config.max_faces {
        return Err(ModelError::Input(format!(
            "the data's face limit {} is over the config's max_faces {}",
            settings.data.max_faces, config.max_faces
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_diff;

    fn settings() -> TrainSettings {
        TrainSettings {
            seed: 3,
            data: DataOptions { max_faces: 24, batch: 2, pool_batches: 2, ..Default::default() },
            optim: AdamWConfig { lr: 1e-3, warmup: 2, ..Default::default() },
            validation_items: 2,
            ..Default::default()
        }
    }

    fn micro() -> Config {
        Config { points: 64, ..Config::micro() }
    }

    /// `tssr validate` rebuilds the run's validation items from its settings alone; the swap
    /// diagnostic gives each item the next one's cloud, and the score sees the difference.
    #[test]
    fn validation_items_rebuild_from_the_settings_and_the_swap_moves_clouds() {
        let dev = Device::Cpu;
        let t = Trainer::new(micro(), settings(), &dev).unwrap();
        let items = t.settings.validation_items(&t.config, 2).unwrap();
        assert_eq!(t.net.validation(&items, t.settings.seed, &dev).unwrap(), t.validation().unwrap());
        let swapped = crate::data::with_clouds_shifted(&items);
        assert_ne!(items[0].cloud, items[1].cloud);
        assert_eq!((&swapped[0].tokens, &swapped[0].cloud), (&items[0].tokens, &items[1].cloud));
        assert_eq!((&swapped[1].tokens, &swapped[1].cloud), (&items[1].tokens, &items[0].cloud));
        let other = t.net.validation(&swapped, t.settings.seed, &dev).unwrap();
        assert_ne!(other.mask_loss, t.validation().unwrap().mask_loss, "the clouds reach the score");
        assert_eq!(crate::data::with_clouds_shifted(&items[..1])[0].cloud, items[0].cloud);
    }

    /// An interrupted run (save after 2 steps, resume, 2 more) ends with bit-identical weights and
    /// optimiser state to an uninterrupted run of 4 steps: TSSR and the AR baseline.
    #[test]
    fn resume_is_bit_identical() {
        resume_is_bit_identical_for(micro());
        resume_is_bit_identical_for(Config { arch: crate::config::Arch::Ar { layers: 2 }, ..micro() });
    }

    fn resume_is_bit_identical_for(cfg: Config) {
        let micro = || cfg.clone();
        let dev = Device::Cpu;
        let mut full = Trainer::new(micro(), settings(), &dev).unwrap();
        let mut losses_full = Vec::new();
        for _ in 0..4 {
            losses_full.push(full.step().unwrap().total);
        }
        let dir = tempfile::tempdir().unwrap();
        let ck = dir.path().join("run.safetensors");
        let mut first = Trainer::new(micro(), settings(), &dev).unwrap();
        let schedule = Schedule { steps: 4, checkpoint_every: 2, minutes: Some(3.0), ..Default::default() };
        first.set_schedule(schedule).unwrap();
        let mut losses_split = vec![first.step().unwrap().total, first.step().unwrap().total];
        first.save(&ck, 1.5).unwrap();
        drop(first);
        let mut resumed = Trainer::resume(&ck, &dev).unwrap();
        assert_eq!(resumed.step_count(), 2);
        assert_eq!(resumed.schedule(), &schedule, "the schedule is part of the stored run");
        assert_eq!(resumed.wall_before(), 1.5);
        for _ in 0..2 {
            losses_split.push(resumed.step().unwrap().total);
        }
        assert_eq!(losses_full, losses_split);
        let (a, b) = (varmap_tensors(full.varmap()), varmap_tensors(resumed.varmap()));
        for (k, t) in &a {
            assert_eq!(max_abs_diff(t, &b[k]), 0.0, "{k}");
        }
        let (ma, mb) = (full.opt.state_tensors(), resumed.opt.state_tensors());
        for (k, t) in &ma {
            assert_eq!(max_abs_diff(t, &mb[k]), 0.0, "{k}");
        }
        let v = resumed.validation().unwrap();
        assert!(v.mask_loss.is_finite() && v.mask_loss > 0.0 && (0.0..=1.0).contains(&v.masked_accuracy), "{v:?}");
    }

    #[test]
    fn an_inference_checkpoint_cannot_be_resumed_and_limits_are_checked() {
        let dev = Device::Cpu;
        let t = Trainer::new(micro(), settings(), &dev).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let w = dir.path().join("weights.safetensors");
        t.save_weights(&w, 0.0).unwrap();
        let e = Trainer::resume(&w, &dev).err().unwrap().to_string();
        assert!(e.contains("weights.safetensors") && e.contains("optimizer state"), "{e}");
        let too_big = TrainSettings { data: DataOptions { max_faces: 10_000, ..settings().data }, ..settings() };
        let e = Trainer::new(micro(), too_big, &dev).err().unwrap().to_string();
        assert!(e.contains("max_faces"), "{e}");
    }

    /// Settings stored before the region mask share existed (a run.json or checkpoint of an older
    /// binary) read with share 0, the paper's noise; a share outside [0, 1] is refused.
    #[test]
    fn older_settings_read_with_no_region_noise_and_a_bad_share_is_refused() {
        let mut json = serde_json::to_value(settings()).unwrap();
        json["losses"].as_object_mut().unwrap().remove("region_mask_share").unwrap();
        let metadata = BTreeMap::from([(KEY_SETTINGS.to_string(), json.to_string())]);
        assert_eq!(TrainSettings::of_checkpoint(&metadata), Some(settings()));
        let bad = TrainSettings { losses: TrainOptions { region_mask_share: 2.0, ..Default::default() }, ..settings() };
        let e = Trainer::new(micro(), bad, &Device::Cpu).err().unwrap().to_string();
        assert!(e.contains("region mask share 2"), "{e}");
    }

    /// `init_from` keeps every weight of the checkpoint, draws only what the new config adds (the
    /// zero-initialised position signals), so the new network computes what the old one did, and it
    /// refuses a checkpoint whose shapes do not fit.
    #[test]
    fn init_from_keeps_the_weights_and_adds_zero_signals() {
        let dev = Device::Cpu;
        let mut old = Trainer::new(micro(), settings(), &dev).unwrap();
        old.step().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let w = dir.path().join("w.safetensors");
        old.save_weights(&w, 0.0).unwrap();
        let with = Config { position_signals: true, ..micro() };
        let (new, added) = Trainer::init_from(with.clone(), settings(), &w, &dev).unwrap();
        assert_eq!(added, vec!["signals.weight".to_string()]);
        assert_eq!(new.step_count(), 0);
        let (a, b) = (varmap_tensors(old.varmap()), varmap_tensors(new.varmap()));
        for (k, t) in &a {
            assert_eq!(max_abs_diff(t, &b[k]), 0.0, "{k}");
        }
        assert_eq!(new.validation().unwrap(), old.validation().unwrap(), "zero signals change nothing");
        let wider = Config { d_model: 64, ..with };
        let e = Trainer::init_from(wider, settings(), &w, &dev).err().unwrap().to_string();
        assert!(e.contains("w.safetensors") && e.contains("shape"), "{e}");
    }
}
