//! The report of `tssr eval --task inpaint|complete`: per case the edited mesh (OBJ) and a PNG
//! (ground truth | the removed part marked | the result, new faces marked), and for the set
//! `edit.json`, `edit.csv` and `edit.md`: the filled region against the removed part and the whole
//! against the ground truth, beside regenerating the whole mesh from the full cloud.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;
use tssr_mesh::io::write_mesh;
use tssr_mesh::render::{Item, Panel};
use tssr_mesh::tokenizer::Frame;
use tssr_model::{evaluate_edit, summarize, Case, EditRow, EditTask, EvalOptions, Model, Row, Summary};

use super::write;

/// The four summaries of an edit evaluation.
#[derive(Serialize)]
struct Summaries {
    /// The new faces against the removed part.
    region: Summary,
    /// Regenerating the whole mesh: its faces in the region against the removed part.
    regen_region: Summary,
    /// The whole edited mesh against the ground truth.
    whole: Summary,
    /// The whole regenerated mesh against the ground truth.
    regen_whole: Summary,
}

impl Summaries {
    /// [`summarize`] over each measure of `rows`, read as generation rows (asked = K, out = new faces).
    fn of(rows: &[EditRow]) -> Summaries {
        let as_rows = |pick: fn(&EditRow) -> Option<tssr_mesh::metrics::Metrics>| -> Vec<Row> {
            rows.iter()
                .map(|r| Row {
                    name: r.name.clone(),
                    gt_faces: r.gt_faces,
                    faces_asked: r.removed,
                    faces_out: r.new_faces,
                    metrics: pick(r),
                    topology: r.topology,
                    seconds: r.seconds,
                    grid_offsets: None,
                })
                .collect()
        };
        Summaries {
            region: summarize(&as_rows(|r| r.region)),
            regen_region: summarize(&as_rows(|r| r.regen_region)),
            whole: summarize(&as_rows(|r| r.whole)),
            regen_whole: summarize(&as_rows(|r| r.regen_whole)),
        }
    }
}

#[derive(Serialize)]
struct EditJson<'a> {
    label: &'a str,
    task: EditTask,
    settings: &'a EvalOptions,
    summary: &'a Summaries,
    rows: &'a [EditRow],
}

/// Where and how an edit evaluation's report is written.
#[derive(Clone, Copy)]
pub struct EditReport<'a> {
    /// The report directory.
    pub dir: &'a Path,
    /// Write a PNG per case.
    pub renders: bool,
    /// The method's name (in edit.json).
    pub label: &'a str,
    /// The Markdown's title.
    pub title: &'a str,
}

/// Run `task` on every case (case `i` seeded by `i`), writing each case's files, then the set's, as
/// `report` says; returns the Markdown.
pub fn evaluate_edits(
    model: &Model,
    cases: &[Case],
    task: EditTask,
    opts: &EvalOptions,
    report: &EditReport<'_>,
) -> Result<String> {
    let EditReport { dir, renders, label, title } = *report;
    crate::commands::create_dir(dir)?;
    let mut rows = Vec::with_capacity(cases.len());
    for (i, case) in cases.iter().enumerate() {
        let o = evaluate_edit(model, case, i as u64, task, opts).map_err(|e| anyhow::anyhow!("{}: {e}", case.name))?;
        write_mesh(&dir.join(format!("{}.obj", case.name)), &o.edit.mesh)?;
        if renders {
            let frame = Frame::fit(&case.mesh, case.up)?;
            let gt = frame.mesh_to_unit(&case.mesh)?;
            let after = frame.mesh_to_unit(&o.edit.mesh)?;
            let new: Vec<bool> = (0..after.num_faces()).map(|f| f >= o.edit.kept_faces).collect();
            let panels = [
                Panel::new(Item::Mesh(&gt), format!("before: {} faces", gt.num_faces())),
                Panel::new(Item::Marked(&gt, &o.removed), format!("region: {} removed", o.row.removed)),
                Panel::new(Item::Marked(&after, &new), format!("after: {} new", o.row.new_faces)),
            ];
            super::save_panels(&panels, 256, &dir.join(format!("{}.png", case.name)))?;
        }
        let f1 = |m: Option<tssr_mesh::metrics::Metrics>| m.map_or("—".into(), |m| format!("{:.3}", m.f1));
        eprintln!(
            "[{}/{}] {}: {} of {} faces removed, {} new; region F1 {} (regenerated {}), whole F1 {} (regenerated {})",
            i + 1,
            cases.len(),
            case.name,
            o.row.removed,
            o.row.gt_faces,
            o.row.new_faces,
            f1(o.row.region),
            f1(o.row.regen_region),
            f1(o.row.whole),
            f1(o.row.regen_whole)
        );
        rows.push(o.row);
    }
    let summary = Summaries::of(&rows);
    let json = EditJson { label, task, settings: opts, summary: &summary, rows: &rows };
    write(&dir.join("edit.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    write(&dir.join("edit.csv"), csv(&rows).as_bytes())?;
    let md = markdown(title, task, &summary, &rows);
    write(&dir.join("edit.md"), md.as_bytes())?;
    Ok(md)
}

fn f(m: Option<tssr_mesh::metrics::Metrics>, pick: fn(&tssr_mesh::metrics::Metrics) -> f64) -> String {
    m.map_or(String::new(), |m| format!("{:.6}", pick(&m)))
}

fn csv(rows: &[EditRow]) -> String {
    let mut s = String::from(
        "name,gt_faces,removed,new_faces,region_f1,region_cd_l1,whole_f1,whole_cd_l1,regen_region_f1,regen_region_cd_l1,regen_whole_f1,regen_whole_cd_l1,non_manifold_edges,degenerate_faces,seconds\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3}",
            r.name,
            r.gt_faces,
            r.removed,
            r.new_faces,
            f(r.region, |m| m.f1),
            f(r.region, |m| m.cd_l1),
            f(r.whole, |m| m.f1),
            f(r.whole, |m| m.cd_l1),
            f(r.regen_region, |m| m.f1),
            f(r.regen_region, |m| m.cd_l1),
            f(r.regen_whole, |m| m.f1),
            f(r.regen_whole, |m| m.cd_l1),
            r.topology.non_manifold_edges,
            r.topology.degenerate_faces,
            r.seconds
        );
    }
    s
}

fn markdown(title: &str, task: EditTask, s: &Summaries, rows: &[EditRow]) -> String {
    let mut md = format!("# {title}\n\n");
    let what = match task {
        EditTask::Inpaint => "a box around a random vertex holding 10–40 % of the faces is regenerated (K = its faces), the rest kept",
        EditTask::Complete => "the faces beyond a random plane (30–70 % quantile) are generated from their side's points (K = their count), the rest kept",
    };
    let _ = writeln!(
        md,
        "{} shapes; {what}. F1 at τ = 0.02 in the [−1, 1] frame; F1 of an empty part counts 0.\n",
        rows.len()
    );
    md.push_str(
        "| measure | median F1 | mean F1 | median CD-L1 | median NC | empty |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for (name, x) in [
        ("region: edit (new faces vs removed part)", &s.region),
        ("region: regenerate all (its faces there vs removed part)", &s.regen_region),
        ("whole: edit vs ground truth", &s.whole),
        ("whole: regenerate all vs ground truth", &s.regen_whole),
    ] {
        let _ = writeln!(
            md,
            "| {name} | {:.3} | {:.3} | {:.4} | {:.3} | {} |",
            x.median.f1, x.mean.f1, x.median.cd_l1, x.median.nc, x.empty
        );
    }
    let _ = writeln!(
        md,
        "\nEdits without a degenerate or non-manifold face: {:.0} %; new faces out / asked {:.2}; {:.2} s per edit.\n",
        100.0 * s.whole.clean,
        s.region.faces_out_over_asked,
        s.region.seconds_per_mesh
    );
    md.push_str(
        "| shape | faces | removed | new | region F1 | regenerated region F1 | whole F1 | regenerated whole F1 |\n",
    );
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|\n");
    let g = |m: Option<tssr_mesh::metrics::Metrics>| m.map_or("—".into(), |m| format!("{:.3}", m.f1));
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.gt_faces,
            r.removed,
            r.new_faces,
            g(r.region),
            g(r.regen_region),
            g(r.whole),
            g(r.regen_whole)
        );
    }
    md
}
