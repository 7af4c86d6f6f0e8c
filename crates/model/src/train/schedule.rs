//! A run's schedule: where it stops and what it writes along the way. It is part of the stored run
//! (every checkpoint holds it), so `tssr train --resume` keeps it; a flag given with `--resume`
//! changes it, and the change is said in the log ("--steps 400 → 800").

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// When a run stops and checkpoints, snapshots, validates and logs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Train until this many steps in total.
    pub steps: u64,
    /// Write the checkpoint every this many steps (and on a stop and at the end): at most this many
    /// steps are lost to a crash.
    pub checkpoint_every: u64,
    /// Keep a weights-only snapshot every this many steps (0: none).
    pub snapshot_every: u64,
    /// Score the validation shapes every this many steps (0: never).
    pub val_every: u64,
    /// A plain log line every this many steps (when stderr is not a terminal).
    pub log_every: u64,
    /// Stop (with a checkpoint) after this many minutes of each invocation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub minutes: Option<f64>,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule {
            steps: 10_000,
            checkpoint_every: 100,
            snapshot_every: 1000,
            val_every: 250,
            log_every: 25,
            minutes: None,
        }
    }
}

/// Schedule fields given on a command line (`None`: keep the stored or default value).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScheduleChange {
    /// See [`Schedule::steps`].
    pub steps: Option<u64>,
    /// See [`Schedule::checkpoint_every`].
    pub checkpoint_every: Option<u64>,
    /// See [`Schedule::snapshot_every`].
    pub snapshot_every: Option<u64>,
    /// See [`Schedule::val_every`].
    pub val_every: Option<u64>,
    /// See [`Schedule::log_every`].
    pub log_every: Option<u64>,
    /// See [`Schedule::minutes`].
    pub minutes: Option<f64>,
}

impl Schedule {
    /// Refuse a schedule the training loop cannot follow.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Input(m));
        if self.steps == 0 {
            return bad("--steps must be at least 1".into());
        }
        if self.checkpoint_every == 0 || self.log_every == 0 {
            return bad("--checkpoint-every and --log-every must be at least 1".into());
        }
        if let Some(m) = self.minutes {
            if !(m.is_finite() && m > 0.0) {
                return bad(format!("--minutes {m}: expected a positive number"));
            }
        }
        Ok(())
    }

    /// This schedule with `change` applied and checked; the changed fields, as "--flag old → new"
    /// (nothing for a value given equal to the stored one).
    pub fn with(&self, change: &ScheduleChange) -> Result<(Schedule, Vec<String>)> {
        let mut out = *self;
        let mut said = Vec::new();
        let mut set = |flag: &str, field: &mut u64, new: Option<u64>| {
            if let Some(v) = new.filter(|v| v != field) {
                said.push(format!("{flag} {field} → {v}"));
                *field = v;
            }
        };
        set("--steps", &mut out.steps, change.steps);
        set("--checkpoint-every", &mut out.checkpoint_every, change.checkpoint_every);
        set("--snapshot-every", &mut out.snapshot_every, change.snapshot_every);
        set("--val-every", &mut out.val_every, change.val_every);
        set("--log-every", &mut out.log_every, change.log_every);
        if let Some(m) = change.minutes.filter(|&m| Some(m) != out.minutes) {
            let old = out.minutes.map_or("none".to_string(), |o| o.to_string());
            said.push(format!("--minutes {old} → {m}"));
            out.minutes = Some(m);
        }
        out.validate()?;
        Ok((out, said))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_are_applied_said_and_checked() {
        let s = Schedule { steps: 400, checkpoint_every: 5, ..Default::default() };
        let (t, said) =
            s.with(&ScheduleChange { steps: Some(800), checkpoint_every: Some(5), ..Default::default() }).unwrap();
        assert_eq!(t, Schedule { steps: 800, ..s });
        assert_eq!(said, vec!["--steps 400 → 800".to_string()]);
        let (u, said) = s.with(&ScheduleChange::default()).unwrap();
        assert_eq!((u, said.len()), (s, 0));
        assert!(s.with(&ScheduleChange { checkpoint_every: Some(0), ..Default::default() }).is_err());
        assert!(s.with(&ScheduleChange { minutes: Some(-1.0), ..Default::default() }).is_err());
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<Schedule>(&json).unwrap(), s);
    }
}
