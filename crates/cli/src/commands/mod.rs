pub mod average;
pub mod bench;
pub mod demo;
pub mod detokenize;
pub mod eval;
pub mod export;
pub mod generate;
pub mod import;
pub mod info;
pub mod inpaint;
pub mod inspect;
pub mod metrics;
pub mod official;
pub mod render;
pub mod sample;
pub mod shapes;
pub mod tokenize;
pub mod train;
pub mod validate;

use std::path::Path;

use anyhow::{Context, Result};

/// Print `value` as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}

/// A progress bar on stderr when it is a terminal (hidden otherwise, where plain log lines serve).
pub fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if tty { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() },
    );
    bar.set_style(ProgressStyle::with_template(template).expect("valid template"));
    bar
}

/// The sampler's progress bar for a run of `model` with `opts` (one tick per step report).
pub fn step_bar(model: &tssr_model::Model, opts: &tssr_model::SamplerOptions) -> indicatif::ProgressBar {
    let len = model.step_reports(opts) as u64;
    progress_bar(len, "{bar:30} step {pos}/{len}  {msg}  [{elapsed_precise}]")
}

/// Move the sampler's bar on for a finished step.
pub fn advance(bar: &indicatif::ProgressBar, r: &tssr_model::StepReport<'_>) {
    bar.set_position(r.step as u64 + 1);
    bar.set_message(format!("{} re-masked", r.masked));
}

/// The log's words on orienting the faces ("" when off), e.g. ", 12 faces turned to face the
/// input points (misoriented edges 30 → 4)".
pub fn orient_note(orient: Option<&tssr_mesh::orient::OrientReport>) -> String {
    let Some(o) = orient else { return String::new() };
    format!(
        ", {} face{} turned to face the input points (misoriented edges {} → {})",
        o.faces_turned,
        if o.faces_turned == 1 { "" } else { "s" },
        o.misoriented_before,
        o.misoriented_after
    )
}

/// The log's words on which candidate was kept ("" without candidates), e.g. "; kept candidate 3 of
/// 4 (Chamfer distance to the input 0.0211; the others 0.0234–0.0310)".
pub fn choice_note(choice: Option<&tssr_model::Choice>) -> String {
    let Some(c) = choice else { return String::new() };
    let others: Vec<f64> = c.distances.iter().enumerate().filter(|&(k, _)| k != c.kept).map(|(_, &d)| d).collect();
    let (lo, hi) = others.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &d| (lo.min(d), hi.max(d)));
    let range = match lo == hi {
        true => format!("{lo:.4}"),
        false => format!("{lo:.4}–{hi:.4}"),
    };
    format!(
        "; kept candidate {} of {} (Chamfer distance to the input {:.4}; the other{} {range})",
        c.kept + 1,
        c.distances.len(),
        c.distances[c.kept],
        if others.len() == 1 { "" } else { "s" }
    )
}

/// Create `dir` (and parents) with a clear error.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create directory", dir.display()))
}
