//! A replay against the recorded official outputs, with the acceptance of official-format.md §8:
//! logits within 10⁻⁴; the classifier, probabilities, encoder outputs and contexts within 2·10⁻⁵; the
//! re-mask scale within 1.2·10⁻⁷ (torch's vectorised `linspace` may differ by one f32 ulp); integer
//! outputs, copies of recorded draws and every tokenizer stage exactly (floats bit for bit, NaN =
//! NaN); argmax outputs equal wherever the top-1 − top-2 logit gap is at least 10⁻³ (the recorded
//! gap where the fixture has one, else ours).

use super::fixture::{Store, Values};
use super::replay::{Predicted, Replay, NEAR_TIE};

/// How one output is compared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// Every element equal (floats bitwise, NaN = NaN).
    Exact,
    /// max |Δ| ≤ the bound.
    Within(f64),
    /// Equal wherever the argmax is not a near tie.
    Argmax,
}

impl std::fmt::Display for Rule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rule::Exact => write!(f, "exact"),
            Rule::Within(t) => write!(f, "≤ {t:.1e}"),
            Rule::Argmax => write!(f, "argmax, gap ≥ {NEAR_TIE:.0e}"),
        }
    }
}

/// The rule for output `name`.
pub fn rule(name: &str, p: &Predicted) -> Rule {
    if p.near_tie.is_some() {
        return Rule::Argmax;
    }
    if name.starts_with("tok") || name == "enc_eps" || name.ends_with("_remask") || matches!(p.values, Values::Int(_)) {
        return Rule::Exact;
    }
    if name == "samp_remask_scale" {
        return Rule::Within(1.2e-7);
    }
    if name.starts_with("seq") && name.contains("_logits") {
        return Rule::Within(1e-4);
    }
    Rule::Within(2e-5)
}

/// One output against its recorded value.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    /// The output.
    pub name: String,
    /// The rule, in words.
    pub rule: String,
    /// max |Δ| over the compared elements (∞ where one side is NaN and the other not).
    pub max_abs: f64,
    /// Elements compared.
    pub compared: usize,
    /// Elements outside the rule.
    pub mismatched: usize,
    /// Argmax elements left uncompared as near ties.
    pub near_ties: usize,
    /// Within the rule.
    pub ok: bool,
    /// What makes the comparison impossible (shape or dtype differ), if anything.
    pub problem: Option<String>,
}

/// Compare every output of `replay` that `recorded` holds.
pub fn compare(replay: &Replay, recorded: &Store) -> Vec<Comparison> {
    let mut out = Vec::new();
    for (name, p) in &replay.tensors {
        if !recorded.contains(name) {
            continue;
        }
        let rule = rule(name, p);
        let mut c = Comparison {
            name: name.clone(),
            rule: rule.to_string(),
            max_abs: 0.0,
            compared: 0,
            mismatched: 0,
            near_ties: 0,
            ok: false,
            problem: None,
        };
        let (shape, dtype, want) = match recorded.get(name) {
            Ok(t) => t,
            Err(e) => {
                c.problem = Some(e.to_string());
                out.push(c);
                continue;
            }
        };
        if shape != p.shape || dtype != p.dtype {
            c.problem = Some(format!("recorded {dtype:?} {shape:?}, computed {:?} {:?}", p.dtype, p.shape));
            out.push(c);
            continue;
        }
        // The near ties: the recorded gaps of this step's pass where the fixture has them, else ours.
        let gap_name = name
            .strip_suffix("_x_sculpt")
            .map(|s| format!("{s}_sculpt_gap"))
            .or_else(|| name.strip_suffix("_x_refine").map(|s| format!("{s}_refine_gap")));
        let recorded_ties: Option<Vec<bool>> = gap_name
            .filter(|g| recorded.contains(g))
            .and_then(|g| recorded.get(&g).ok())
            .map(|(_, _, gaps)| gaps.to_f64().iter().map(|&g| g < NEAR_TIE as f64).collect());
        let ties = match rule {
            Rule::Argmax => recorded_ties.or_else(|| p.near_tie.clone()),
            _ => None,
        };
        let (got, want) = (p.values.to_f64(), want.to_f64());
        for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
            if ties.as_ref().is_some_and(|t| t.get(i).copied().unwrap_or(false)) {
                c.near_ties += 1;
                continue;
            }
            c.compared += 1;
            let both_nan = g.is_nan() && w.is_nan();
            let d = if both_nan {
                0.0
            } else if g.is_nan() || w.is_nan() {
                f64::INFINITY
            } else {
                (g - w).abs()
            };
            c.max_abs = c.max_abs.max(d);
            let bad = match rule {
                Rule::Within(t) => d > t,
                _ => !both_nan && (g.to_bits() != w.to_bits()),
            };
            c.mismatched += bad as usize;
        }
        c.ok = c.mismatched == 0;
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::Dtype;

    fn pred(values: Values, near_tie: Option<Vec<bool>>) -> Predicted {
        Predicted { shape: vec![values.len()], dtype: Dtype::F32, values, near_tie }
    }

    #[test]
    fn rules_follow_section_8() {
        let f = pred(Values::F32(vec![0.0]), None);
        assert_eq!(rule("seq0_flag1_logits", &f), Rule::Within(1e-4));
        assert_eq!(rule("seq0_flag1_logits_evalcast", &f), Rule::Within(1e-4));
        assert_eq!(rule("seq1_flag0_acc", &f), Rule::Within(2e-5));
        assert_eq!(rule("enc_context_sampled", &f), Rule::Within(2e-5));
        assert_eq!(rule("samp_remask_scale", &f), Rule::Within(1.2e-7));
        assert_eq!(rule("tok_box_tie_recon", &f), Rule::Exact);
        assert_eq!(rule("enc_eps", &f), Rule::Exact);
        assert_eq!(rule("samp_time_idx", &pred(Values::Int(vec![0]), None)), Rule::Exact);
        assert_eq!(rule("samp_full_final", &pred(Values::Int(vec![0]), Some(vec![false]))), Rule::Argmax);
    }
}
