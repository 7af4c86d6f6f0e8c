//! Best of K ([`SamplerOptions::candidates`]; an addition to the paper's sampler): sample K meshes
//! from seeds drawn from the run's seed and keep the one whose surface is closest to the input
//! points. The score reads only the input, never a ground truth, so a user's run does exactly what
//! an evaluation measures; it costs K sampler runs.

use tssr_mesh::metrics::chamfer_to_points;
use tssr_mesh::{Mesh, PointCloud};

use crate::error::{ModelError, Result};
use crate::tssr::sampler::{SamplerOptions, StepReport};

/// What choosing among candidates found.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// The candidate kept (from 0; candidate 0 is the run with the options' own seed).
    pub kept: usize,
    /// Each candidate's Chamfer distance to the input points in the unit frame
    /// ([`chamfer_to_points`]); infinite for one that decoded to nothing.
    pub distances: Vec<f64>,
}

/// The seed of candidate `k`: the options' own for the first, then SplitMix64 draws from it, so
/// that runs with neighbouring seeds share no candidate.
pub fn candidate_seed(seed: u64, k: usize) -> u64 {
    if k == 0 {
        return seed;
    }
    let mut z = seed.wrapping_add((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Run `sample` once per candidate `k` of `opts` (each with its [`candidate_seed`]) and keep the result
/// whose unit-frame mesh (`unit`) is closest to `cloud`; ties keep the earlier candidate. The step
/// reports go on to `on_step` numbered across the runs (candidate k's step j as step k·T + j of
/// K·T, T = `steps_each`). With one candidate `sample` runs once, unscored, and nothing is chosen.
/// `opts` is checked first ([`SamplerOptions::check`]), before any run.
pub(crate) fn best_of<T>(
    opts: &SamplerOptions,
    steps_each: usize,
    cloud: &PointCloud,
    mut on_step: impl FnMut(&StepReport<'_>),
    mut sample: impl FnMut(usize, &SamplerOptions, &mut dyn FnMut(&StepReport<'_>)) -> Result<T>,
    unit: impl Fn(&T) -> &Mesh,
) -> Result<(T, Option<Choice>)> {
    opts.check().map_err(|e| ModelError::Input(format!("sampler: {e}")))?;
    let k_all = opts.candidates;
    if k_all == 1 {
        return Ok((sample(0, opts, &mut on_step)?, None));
    }
    let mut best: Option<T> = None;
    let mut choice = Choice { kept: 0, distances: Vec::with_capacity(k_all) };
    for k in 0..k_all {
        let candidate = SamplerOptions { seed: candidate_seed(opts.seed, k), ..*opts };
        let result = sample(k, &candidate, &mut |r: &StepReport<'_>| {
            on_step(&StepReport { step: k * steps_each + r.step, steps: k_all * steps_each, ..*r })
        })?;
        // As many surface samples as the input has points; one sampling seed for every candidate.
        let d = chamfer_to_points(unit(&result), cloud, cloud.len(), opts.seed).unwrap_or(f64::INFINITY);
        if best.is_none() || d < choice.distances[choice.kept] {
            choice.kept = k;
            best = Some(result);
        }
        choice.distances.push(d);
    }
    Ok((best.expect("at least two candidates ran"), Some(choice)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn seeds_start_at_the_runs_own_and_neighbouring_runs_share_none() {
        assert_eq!(candidate_seed(7, 0), 7);
        let of = |seed| (0..8).map(|k| candidate_seed(seed, k)).collect::<HashSet<_>>();
        let (a, b) = (of(0), of(1));
        assert_eq!(a.len(), 8);
        assert!(a.is_disjoint(&b), "{a:?} {b:?}");
    }

    /// A unit square at height `z` in the unit frame.
    fn square(z: f32) -> Mesh {
        Mesh::new(vec![[-0.5, -0.5, z], [0.5, -0.5, z], [0.5, 0.5, z], [-0.5, 0.5, z]], vec![[0, 1, 2], [0, 2, 3]])
            .unwrap()
    }

    #[test]
    fn the_closest_candidate_is_kept_and_steps_are_numbered_across_runs() {
        let cloud = tssr_mesh::pointcloud::sample_points(&square(0.0), 500, 3).unwrap();
        // Candidate k lies |k − 2| / 10 off the points (an empty mesh for candidate 4).
        let opts = SamplerOptions { candidates: 5, seed: 11, ..Default::default() };
        let mut seeds = Vec::new();
        let mut steps = Vec::new();
        let (kept, choice) = best_of(
            &opts,
            3,
            &cloud,
            |r| steps.push((r.step, r.steps)),
            |_, o, hook| {
                let k = seeds.len();
                seeds.push(o.seed);
                for j in 0..3 {
                    hook(&StepReport { step: j, steps: 3, tokens: &[], masked: 0 });
                }
                Ok(match k {
                    4 => (k, Mesh::empty()),
                    _ => (k, square((k as f32 - 2.0).abs() / 10.0)),
                })
            },
            |(_, m)| m,
        )
        .unwrap();
        assert_eq!(kept.0, 2);
        let choice = choice.unwrap();
        assert_eq!(choice.kept, 2);
        assert_eq!(choice.distances.len(), 5);
        assert!(choice.distances[2] < choice.distances[1] && choice.distances[1] < choice.distances[0]);
        assert!(choice.distances[4].is_infinite());
        assert_eq!(seeds, (0..5).map(|k| candidate_seed(11, k)).collect::<Vec<_>>());
        assert_eq!(steps, (0..15).map(|s| (s, 15)).collect::<Vec<_>>());
    }

    #[test]
    fn one_candidate_runs_once_unscored_with_the_reports_as_they_are() {
        let cloud = tssr_mesh::pointcloud::sample_points(&square(0.0), 50, 3).unwrap();
        let mut runs = 0;
        let mut steps = Vec::new();
        let (_, choice) = best_of(
            &SamplerOptions { candidates: 1, ..Default::default() },
            5,
            &cloud,
            |r| steps.push((r.step, r.steps)),
            |_, o, hook| {
                runs += 1;
                assert_eq!(o.seed, 0);
                hook(&StepReport { step: 1, steps: 4, tokens: &[], masked: 0 });
                Ok(Mesh::empty())
            },
            |m| m,
        )
        .unwrap();
        assert_eq!((runs, choice, steps), (1, None, vec![(1, 4)]));
    }
}
