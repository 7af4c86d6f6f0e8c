//! An evaluation report directory: per mesh an OBJ and a PNG (input points | output | ground truth),
//! `sheet.png` (the first cases' renders, one view each, on one page), and for the set
//! `report.csv`, `report.json`, `report.md` (laid out like the paper's Table 1) and `index.html`
//! (sortable tables and every case in 3D, self-contained: [`html`]; it opens from disk, the PNGs
//! beside it are its fallback). Every file is written atomically.

pub mod edit;
mod html;
mod scene;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;
use tssr_mesh::atomic::write_bytes_atomic;
use tssr_mesh::io::write_mesh;
use tssr_mesh::render::{render_panels, tile, Image, Item, Panel, RenderOptions};
use tssr_mesh::Mesh;
use tssr_model::{ceiling, evaluate, summarize, Case, EvalOptions, Outcome, Row, Summary};
use tssr_model::{Condition, Model};

pub struct Report {
    dir: PathBuf,
    renders: bool,
    /// Cases on the contact sheet: the first this many (0: no sheet).
    sheet: usize,
    /// Their renders, one row of panels each.
    sheet_rows: Vec<Image>,
    rows: Vec<Row>,
    /// The quantisation ceiling of each case ([`tssr_model::ceiling`]), beside its row.
    ceiling: Vec<Row>,
    /// The 3D scene of each case, beside its row (for the page).
    scenes: Vec<scene::Scene>,
    bins: u32,
}

#[derive(Serialize)]
struct ReportJson<'a, S: Serialize> {
    label: &'a str,
    settings: &'a S,
    summary: &'a Summary,
    /// The same measures of the ground truth's own tokens at the model's V (the quantisation ceiling).
    ceiling: &'a Summary,
    rows: &'a [Row],
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_bytes_atomic(path, bytes).with_context(|| format!("{}: cannot write", path.display()))
}

impl Report {
    /// A report in `dir`: with `renders`, a PNG per case and a contact sheet of the first `sheet`
    /// cases.
    pub fn new(dir: &Path, renders: bool, sheet: usize) -> Result<Report> {
        crate::commands::create_dir(dir)?;
        Ok(Report {
            dir: dir.to_path_buf(),
            renders,
            sheet: if renders { sheet } else { 0 },
            sheet_rows: Vec::new(),
            rows: Vec::new(),
            ceiling: Vec::new(),
            scenes: Vec::new(),
            bins: 0,
        })
    }

    /// Generate and measure every case (case `i` seeded by `i`), writing its files and logging a line.
    pub fn evaluate_all(&mut self, model: &Model, cases: &[Case], opts: &EvalOptions) -> Result<()> {
        for (i, case) in cases.iter().enumerate() {
            let outcome = evaluate(model, case, i as u64, opts).with_context(|| format!("evaluating {}", case.name))?;
            self.bins = model.config().bins;
            self.ceiling.push(ceiling(self.bins, case, i as u64, opts)?);
            let r = self.add(case, outcome)?;
            eprintln!(
                "[{}/{}] {}: {} faces asked → {} after welding, F1 {} ({:.1} s)",
                i + 1,
                cases.len(),
                r.name,
                r.faces_asked,
                r.faces_out,
                r.metrics.map_or("—".into(), |m| format!("{:.3}", m.f1)),
                r.seconds
            );
        }
        Ok(())
    }

    /// Write the files of one outcome and keep its row.
    fn add(&mut self, case: &Case, outcome: Outcome) -> Result<&Row> {
        let Outcome { row, condition, generation } = outcome;
        if !generation.mesh.is_empty() {
            write_mesh(&self.dir.join(format!("{}.obj", row.name)), &generation.mesh)?;
        }
        let reference = condition.frame.mesh_to_unit(&case.mesh)?;
        if self.renders {
            let generated = format!("generated: {}/{} faces", row.faces_out, row.faces_asked);
            let reference = Some((&case.mesh, format!("ground truth: {} faces", case.mesh.num_faces())));
            let png = self.dir.join(format!("{}.png", row.name));
            render_sheet(&condition, &generation.unit, generated, reference, 320, &png)?;
        }
        if self.sheet_rows.len() < self.sheet {
            let f1 = row.metrics.map_or("—".into(), |m| format!("{:.2}", m.f1));
            let panels = [
                Panel::new(Item::Points(&condition.cloud), row.name.clone()),
                Panel::new(
                    Item::Mesh(&generation.unit),
                    format!("{}/{} faces, F1 {f1}", row.faces_out, row.faces_asked),
                ),
                Panel::new(Item::Mesh(&reference), format!("truth: {}", case.mesh.num_faces())),
            ];
            let opts = RenderOptions { width: 240, height: 240, wireframe: true, views: 1, ..Default::default() };
            self.sheet_rows.push(render_panels(&panels, &opts));
        }
        self.scenes.push(scene::Scene::new(&condition.cloud, &generation.unit, Some(&reference)));
        self.rows.push(row);
        Ok(self.rows.last().expect("just pushed"))
    }

    /// Write the tables; returns the summary and the Markdown.
    pub fn finish(self, label: &str, settings: &EvalOptions, title: &str) -> Result<(Summary, String)> {
        let summary = summarize(&self.rows);
        let ceiling = summarize(&self.ceiling);
        write(&self.dir.join("report.csv"), csv(&self.rows).as_bytes())?;
        let json = ReportJson { label, settings, summary: &summary, ceiling: &ceiling, rows: &self.rows };
        write(&self.dir.join("report.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
        let ceiling_label = format!("ceiling: the GT's own tokens at V = {}", self.bins);
        let md = markdown(title, settings, &[(label, &summary), (&ceiling_label, &ceiling)], &self.rows);
        write(&self.dir.join("report.md"), md.as_bytes())?;
        let page = html::page(&html::Page {
            title,
            settings: &settings_sentence(settings, &summary),
            note: &note(&summary, "clean"),
            summaries: &[(label, &summary), (&ceiling_label, &ceiling)],
            rows: &self.rows,
            ceiling: &self.ceiling,
            scenes: &self.scenes,
            pngs: self.renders,
        });
        write(&self.dir.join("index.html"), page.as_bytes())?;
        if !self.sheet_rows.is_empty() {
            let png = self.dir.join("sheet.png");
            tile(&self.sheet_rows, 2).save_png(&png).with_context(|| format!("{}: cannot write", png.display()))?;
        }
        Ok((summary, md))
    }
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.digits$}"))
}

fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "name,gt_faces,faces_asked,faces_out,hd,cd_l1,cd_l2,nc,f1,facing,components,boundary_edges,non_manifold_edges,misoriented_edges,degenerate_faces,watertight,seconds\n",
    );
    for r in rows {
        let m = r.metrics.as_ref();
        let t = &r.topology;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3}",
            r.name,
            r.gt_faces,
            r.faces_asked,
            r.faces_out,
            m.map_or(String::new(), |m| format!("{:.6}", m.hd)),
            m.map_or(String::new(), |m| format!("{:.6}", m.cd_l1)),
            m.map_or(String::new(), |m| format!("{:.6}", m.cd_l2)),
            m.map_or(String::new(), |m| format!("{:.6}", m.nc)),
            m.map_or(String::new(), |m| format!("{:.6}", m.f1)),
            m.map_or(String::new(), |m| format!("{:.6}", m.facing)),
            t.components,
            t.boundary_edges,
            t.non_manifold_edges,
            t.misoriented_edges,
            t.degenerate_faces,
            t.watertight,
            r.seconds
        );
    }
    s
}

/// The settings line of the report (the summary `s` gives the number of meshes).
fn settings_sentence(o: &EvalOptions, s: &Summary) -> String {
    format!(
        "{} meshes; strategy {}; sampler {:?}, T = {}, σ = {}, τ = {}, re-mask invalid faces {}, face grammar {}; weld {} bin(s), manifold weld {}, manifold filter {}, vertex fit {}, orient {}, candidates {}; metrics on {} samples per surface, F1 at τ = 0.02 in the [−1, 1] frame.",
        s.meshes,
        o.strategy.name(),
        o.sampler.method,
        o.sampler.steps,
        o.sampler.sigma,
        o.sampler.temperature,
        o.sampler.remask_invalid,
        o.sampler.face_grammar,
        o.sampler.weld,
        o.sampler.manifold_weld,
        o.sampler.manifold,
        o.sampler.fit,
        o.sampler.orient,
        o.sampler.candidates,
        o.metric_points
    )
}

/// The note under the summary table (`clean`: how the column's name is written).
fn note(s: &Summary, clean: &str) -> String {
    let mut note = format!(
        "Means; {clean}: no degenerate and no non-manifold faces. Median CD-L1 {:.4}, median NC {:.4}, \
         median facing {:.4} (NC with the sign kept: the winding counts), median misoriented edges {}.",
        s.median.cd_l1, s.median.nc, s.median.facing, s.misoriented_edges
    );
    if let Some(g) = s.grid_offsets.filter(|g| g.total() > 0) {
        let share = |k: usize| 100.0 * k as f64 / g.total() as f64;
        let _ = write!(
            note,
            " Sampled vertices against the ground truth's on the grid (before welding and fitting): {:.0} % on one, \
             {:.0} % one bin off, {:.0} % farther.",
            share(g.exact),
            share(g.one_bin),
            share(g.farther)
        );
    }
    note
}

/// The report: settings, one summary line per `(label, summary)` (the model's first), the rows.
fn markdown(title: &str, o: &EvalOptions, lines: &[(&str, &Summary)], rows: &[Row]) -> String {
    let s = lines[0].1;
    let mut md = format!("# {title}\n\n");
    let _ = writeln!(md, "{}\n", settings_sentence(o, s));
    md.push_str("| method | HD ↓ | CD-L1 ↓ | CD-L2 (×10³) ↓ | NC ↑ | F1 ↑ | median F1 | clean | watertight | empty | s / mesh |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (name, s) in lines {
        let m = &s.mean;
        let _ = writeln!(
            md,
            "| {name} | {:.4} | {:.4} | {:.3} | {:.4} | {:.4} | {:.4} | {:.0}% | {:.0}% | {} | {:.2} |",
            m.hd,
            m.cd_l1,
            m.cd_l2,
            m.nc,
            m.f1,
            s.median.f1,
            100.0 * s.clean,
            100.0 * s.watertight,
            s.empty,
            s.seconds_per_mesh
        );
    }
    md.push('\n');
    let _ = writeln!(md, "{}\n", note(s, "`clean`"));
    md.push_str("| mesh | GT faces | asked | out | HD | CD-L1 | CD-L2 | NC | F1 | non-manifold edges | degenerate | watertight |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|\n");
    for r in rows {
        let m = r.metrics.as_ref();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.gt_faces,
            r.faces_asked,
            r.faces_out,
            fmt_opt(m.map(|m| m.hd), 4),
            fmt_opt(m.map(|m| m.cd_l1), 4),
            fmt_opt(m.map(|m| m.cd_l2), 3),
            fmt_opt(m.map(|m| m.nc), 4),
            fmt_opt(m.map(|m| m.f1), 4),
            r.topology.non_manifold_edges,
            r.topology.degenerate_faces,
            if r.topology.watertight { "yes" } else { "no" }
        );
    }
    md
}

/// The sheet of one generation, in the unit frame (z up) where the model's cloud and output live, so
/// all panels share a camera: input points | generated (`generated`: its caption) | the reference
/// mesh in the input's frame (the input mesh or the ground truth) with its caption, at `size` px.
pub fn render_sheet(
    cond: &Condition,
    generated_unit: &Mesh,
    generated: String,
    reference: Option<(&Mesh, String)>,
    size: u32,
    png: &Path,
) -> Result<()> {
    let mut panels = vec![
        Panel { item: Item::Points(&cond.cloud), caption: format!("input: {} points", cond.cloud.len()) },
        Panel { item: Item::Mesh(generated_unit), caption: generated },
    ];
    let unit;
    if let Some((mesh, caption)) = reference {
        unit = cond.frame.mesh_to_unit(mesh)?;
        panels.push(Panel { item: Item::Mesh(&unit), caption });
    }
    save_panels(&panels, size, png)
}

/// Write `panels` side by side as a PNG: two views each, wireframe on, `size` pixels a view.
pub fn save_panels(panels: &[Panel<'_>], size: u32, png: &Path) -> Result<()> {
    let opts = RenderOptions { width: size, height: size, wireframe: true, views: 2, ..Default::default() };
    render_panels(panels, &opts).save_png(png).with_context(|| format!("{}: cannot write", png.display()))?;
    Ok(())
}
