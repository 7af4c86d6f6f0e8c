//! The report's `index.html`: the settings, the summary and per-mesh tables as sortable HTML tables,
//! then every case as three interactive 3D views (input points | generated | ground truth, see
//! `viewer.js`, drawn with the vendored three.js: `vendor/three/README.md`) beside its numbers, with
//! its PNG sheet as the fallback. Self-contained: the styles, the scripts and every case's scene are in
//! the page (it opens from disk with no network); only the PNGs are files beside it.

use std::fmt::Write as _;

use tssr_model::{Row, Summary};

use super::fmt_opt;
use super::scene::Scene;

const TEMPLATE: &str = include_str!("page.html");
const CSS: &str = include_str!("page.css");
const SORT_JS: &str = include_str!("sort.js");
const VIEWER_JS: &str = include_str!("viewer.js");
/// three.js and its OrbitControls as one classic script (the global `THREE`), licence included.
const THREE_JS: &str = include_str!("vendor/three/three.min.js");

/// What the page shows.
pub struct Page<'a> {
    pub title: &'a str,
    /// The settings sentence (as the Markdown's).
    pub settings: &'a str,
    /// The note under the summary table.
    pub note: &'a str,
    /// One summary line per `(label, summary)`: the model's first.
    pub summaries: &'a [(&'a str, &'a Summary)],
    pub rows: &'a [Row],
    /// The quantisation ceiling of each row (may be shorter than `rows`).
    pub ceiling: &'a [Row],
    /// The 3D scene of each row (may be shorter than `rows`: a case without one has no views).
    pub scenes: &'a [Scene],
    /// Whether `<name>.png` sheets are beside the page.
    pub pngs: bool,
}

/// Text for HTML text and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A file name as a relative URL (every byte but the unreserved ones percent-encoded).
fn url_path(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for b in name.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// JSON for a `<script type="application/json">` block: no `<` (so no `</script>`), still valid JSON.
fn script_json(json: &str) -> String {
    json.replace('<', "\\u003c")
}

/// Fill `{{key}}` markers in one pass (filled text is not scanned again).
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + values.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        match after.find("}}").and_then(|end| values.iter().find(|(k, _)| *k == &after[..end]).map(|(_, v)| (end, v))) {
            Some((end, v)) => {
                out.push_str(v);
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// A table cell: its text, its sort key (`data-v`; `Some("")` for a missing value, sorted last) and
/// a class.
struct Cell {
    text: String,
    sort: Option<String>,
    class: &'static str,
}

fn num(v: Option<f64>, digits: usize) -> Cell {
    let v = v.filter(|x| x.is_finite());
    Cell { text: fmt_opt(v, digits), sort: Some(v.map_or(String::new(), |x| format!("{x}"))), class: "" }
}

fn count(n: usize) -> Cell {
    Cell { text: n.to_string(), sort: Some(n.to_string()), class: "" }
}

/// A count that is a problem when it is not zero.
fn problem(n: usize) -> Cell {
    Cell { class: if n > 0 { "bad" } else { "" }, ..count(n) }
}

fn percent(share: f64) -> Cell {
    let text = if share.is_finite() { format!("{:.0}%", 100.0 * share) } else { "—".into() };
    Cell { text, ..num(Some(share), 0) }
}

fn yes_no(b: bool) -> Cell {
    Cell { text: if b { "yes" } else { "no" }.into(), sort: Some(u8::from(b).to_string()), class: "c" }
}

/// One column heading: its text and its tooltip.
type Head = (&'static str, &'static str);

/// A sortable table; each row is its `<tr>` attributes and cells (the first cell's text is HTML).
fn table(attrs: &str, heads: &[Head], rows: &[(String, Vec<Cell>)]) -> String {
    let mut h = format!("<div class=\"table-wrap\"><table class=\"sortable\"{attrs}>\n<thead><tr>");
    for (text, title) in heads {
        let _ = write!(h, "<th title=\"{}\">{}</th>", escape(title), escape(text));
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for (tr, cells) in rows {
        let _ = write!(h, "<tr{tr}>");
        for (k, c) in cells.iter().enumerate() {
            h.push_str("<td");
            if !c.class.is_empty() {
                let _ = write!(h, " class=\"{}\"", c.class);
            }
            if let Some(v) = &c.sort {
                let _ = write!(h, " data-v=\"{}\"", escape(v));
            }
            let text = if k == 0 { c.text.clone() } else { escape(&c.text) };
            let _ = write!(h, ">{text}</td>");
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody></table></div>");
    h
}

fn summary_table(summaries: &[(&str, &Summary)]) -> String {
    let heads: [Head; 11] = [
        ("method", ""),
        ("HD ↓", "mean Hausdorff distance, [−1, 1] frame"),
        ("CD-L1 ↓", "mean Chamfer L1"),
        ("CD-L2 (×10³) ↓", "mean Chamfer L2 ×10³"),
        ("NC ↑", "mean normal consistency"),
        ("F1 ↑", "mean F1 at τ = 0.02"),
        ("median F1", ""),
        ("clean", "share of outputs with no degenerate and no non-manifold faces"),
        ("watertight", "share of watertight outputs"),
        ("empty", "outputs where every face collapsed"),
        ("s / mesh", "mean generation time"),
    ];
    let rows: Vec<(String, Vec<Cell>)> = summaries
        .iter()
        .map(|(name, s)| {
            let m = &s.mean;
            let label = Cell { text: escape(name), sort: None, class: "" };
            let cells = vec![
                label,
                num(Some(m.hd), 4),
                num(Some(m.cd_l1), 4),
                num(Some(m.cd_l2), 3),
                num(Some(m.nc), 4),
                num(Some(m.f1), 4),
                num(Some(s.median.f1), 4),
                percent(s.clean),
                percent(s.watertight),
                problem(s.empty),
                num(Some(s.seconds_per_mesh), 2),
            ];
            (String::new(), cells)
        })
        .collect();
    table(" id=\"summary-table\"", &heads, &rows)
}

fn case_id(i: usize) -> String {
    format!("case-{i}")
}

fn meshes_table(rows: &[Row], ceiling: &[Row]) -> String {
    let heads: [Head; 16] = [
        ("mesh", "a name leads to its case"),
        ("GT faces", "ground truth faces after tokenization"),
        ("asked", "faces asked of the model"),
        ("out", "faces after decoding and welding"),
        ("HD", "Hausdorff distance"),
        ("CD-L1", "Chamfer L1"),
        ("CD-L2", "Chamfer L2 ×10³"),
        ("NC", "normal consistency"),
        ("F1", "F1 at τ = 0.02"),
        ("ceiling F1", "F1 of the ground truth's own tokens at the model's V"),
        ("parts", "connected components"),
        ("boundary edges", "edges on one face"),
        ("non-manifold edges", "edges on more than two faces"),
        ("degenerate", "faces with a repeated vertex or zero area"),
        ("watertight", ""),
        ("s", "generation time, seconds"),
    ];
    let body: Vec<(String, Vec<Cell>)> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let m = r.metrics.as_ref();
            let t = &r.topology;
            let name = Cell {
                text: format!("<a href=\"#{}\">{}</a>", case_id(i), escape(&r.name)),
                sort: Some(r.name.to_lowercase()),
                class: "",
            };
            let out = Cell { class: if r.faces_out == 0 { "bad" } else { "" }, ..count(r.faces_out) };
            let cells = vec![
                name,
                count(r.gt_faces),
                count(r.faces_asked),
                out,
                num(m.map(|m| m.hd), 4),
                num(m.map(|m| m.cd_l1), 4),
                num(m.map(|m| m.cd_l2), 3),
                num(m.map(|m| m.nc), 4),
                num(m.map(|m| m.f1), 4),
                num(ceiling.get(i).and_then(|c| c.metrics.as_ref()).map(|m| m.f1), 4),
                count(t.components),
                count(t.boundary_edges),
                problem(t.non_manifold_edges),
                problem(t.degenerate_faces),
                yes_no(t.watertight),
                num(Some(r.seconds), 2),
            ];
            (format!(" data-case=\"{}\"", case_id(i)), cells)
        })
        .collect();
    table(" id=\"mesh-table\" data-orders=\"case-list\"", &heads, &body)
}

/// The numbers beside a case's views.
fn numbers(r: &Row, ceiling: Option<&Row>) -> String {
    let m = r.metrics.as_ref();
    let t = &r.topology;
    let f = |v: Option<f64>, d: usize| fmt_opt(v, d);
    let mut items: Vec<(&str, String, bool)> = vec![
        ("faces GT / asked / out", format!("{} / {} / {}", r.gt_faces, r.faces_asked, r.faces_out), r.faces_out == 0),
        ("F1", f(m.map(|m| m.f1), 4), false),
    ];
    if let Some(c) = ceiling {
        items.push(("ceiling F1", f(c.metrics.as_ref().map(|m| m.f1), 4), false));
    }
    items.extend([
        ("CD-L1", f(m.map(|m| m.cd_l1), 4), false),
        ("CD-L2 (×10³)", f(m.map(|m| m.cd_l2), 3), false),
        ("HD", f(m.map(|m| m.hd), 4), false),
        ("NC", f(m.map(|m| m.nc), 4), false),
        ("parts", t.components.to_string(), false),
        ("boundary edges", t.boundary_edges.to_string(), false),
        ("non-manifold edges", t.non_manifold_edges.to_string(), t.non_manifold_edges > 0),
        ("degenerate faces", t.degenerate_faces.to_string(), t.degenerate_faces > 0),
        ("watertight", if t.watertight { "yes" } else { "no" }.to_string(), false),
        ("time", format!("{:.2} s", r.seconds), false),
    ]);
    let mut h = String::from("<dl class=\"numbers\">");
    for (k, v, bad) in items {
        let class = if bad { " class=\"bad\"" } else { "" };
        let _ = write!(h, "<dt>{}</dt><dd{class}>{}</dd>", escape(k), escape(&v));
    }
    h.push_str("</dl>");
    h
}

fn case_section(i: usize, r: &Row, ceiling: Option<&Row>, scene: Option<&Scene>, png: bool) -> String {
    let id = case_id(i);
    let name = escape(&r.name);
    let mut h = format!("<section class=\"case\" id=\"{id}\">\n<h3><a href=\"#{id}\">{name}</a>");
    if r.faces_out == 0 {
        h.push_str(" <span class=\"empty-note\">empty output</span>");
    }
    h.push_str("</h3>\n<div class=\"case-body\">\n");
    if let Some(s) = scene {
        let points = if s.points_shown < s.points {
            format!("input: {} points ({} shown)", s.points, s.points_shown)
        } else {
            format!("input: {} points", s.points)
        };
        let generated = if r.faces_out == 0 {
            format!("generated: empty output (0/{} faces)", r.faces_asked)
        } else {
            format!("generated: {}/{} faces", r.faces_out, r.faces_asked)
        };
        let reference = s.reference_faces.map_or("no ground truth".to_string(), |n| format!("ground truth: {n} faces"));
        h.push_str("<div class=\"views\">");
        for (item, caption) in [("points", points), ("gen", generated), ("gt", reference)] {
            let caption = escape(&caption);
            let _ = write!(
                h,
                "<figure><canvas width=\"280\" height=\"280\" data-item=\"{item}\" aria-label=\"{name}: {caption}\"></canvas><figcaption>"
            );
            // The generated view can show the ground truth in its place (viewer.js).
            if item == "gen" && s.reference_faces.is_some() {
                let _ = write!(
                    h,
                    "<span class=\"what\">{caption}</span> <button type=\"button\" class=\"flip\" aria-pressed=\"false\" title=\"show the ground truth in this view, and back\">⇄ ground truth</button>"
                );
            } else {
                h.push_str(&caption);
            }
            h.push_str("</figcaption></figure>");
        }
        h.push_str("</div>\n");
    }
    h.push_str(&numbers(r, ceiling));
    h.push_str("\n</div>\n");
    if png {
        let _ = writeln!(
            h,
            "<img class=\"sheet\" src=\"{}.png\" alt=\"{name}: input points, generated, ground truth\" width=\"960\" loading=\"lazy\">",
            escape(&url_path(&r.name))
        );
    }
    if let Some(s) = scene {
        let _ = writeln!(h, "<script type=\"application/json\" class=\"scene\">{}</script>", script_json(&s.json));
    }
    h.push_str("</section>\n");
    h
}

/// The page.
pub fn page(p: &Page<'_>) -> String {
    let mut cases = String::new();
    for (i, r) in p.rows.iter().enumerate() {
        cases.push_str(&case_section(i, r, p.ceiling.get(i), p.scenes.get(i), p.pngs));
    }
    let png_control =
        if p.pngs { "<label><input type=\"checkbox\" id=\"opt-png\"> still images (PNG)</label>\n" } else { "" };
    let noscript_png = if p.pngs { "; the still images are shown instead" } else { "" };
    fill(
        TEMPLATE,
        &[
            ("version", env!("CARGO_PKG_VERSION")),
            ("title", &escape(p.title)),
            ("settings", &escape(p.settings)),
            ("note", &escape(p.note)),
            ("css", CSS),
            ("summary", &summary_table(p.summaries)),
            ("meshes", &meshes_table(p.rows, p.ceiling)),
            ("png_control", png_control),
            ("noscript_png", noscript_png),
            ("cases", &cases),
            ("sort_js", SORT_JS),
            ("three_js", THREE_JS),
            ("viewer_js", VIEWER_JS),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    use tssr_mesh::metrics::Metrics;
    use tssr_mesh::topology::topology;
    use tssr_mesh::{Mesh, PointCloud};

    fn tetra() -> Mesh {
        let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Mesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    fn row(name: &str, out: &Mesh, f1: Option<f64>) -> Row {
        Row {
            name: name.into(),
            gt_faces: 4,
            faces_asked: 4,
            faces_out: out.num_faces(),
            metrics: f1.map(|f1| Metrics { hd: 0.1, cd_l1: 0.05, cd_l2: 1.5, nc: 0.9, f1, facing: 0.8 }),
            topology: topology(out),
            seconds: 0.25,
            grid_offsets: None,
        }
    }

    /// A page of three cases: a good one, an empty output, one with HTML in its name.
    fn sample(pngs: bool) -> String {
        let cloud = tssr_mesh::pointcloud::sample_points(&tetra(), 300, 0).unwrap();
        let outs = [tetra(), Mesh::empty(), tetra()];
        let rows = vec![
            row("shape000_box", &outs[0], Some(0.75)),
            row("val001_empty", &outs[1], None),
            row("<b>bad & \"odd\" 'name'</b>", &outs[2], Some(0.5)),
        ];
        let scenes: Vec<Scene> = outs.iter().map(|m| Scene::new(&cloud, m, Some(&tetra()))).collect();
        let summary = tssr_model::summarize(&rows);
        page(&Page {
            title: "TSSR <test> on validation:3",
            settings: "3 meshes; T = 8.",
            note: "Means.",
            summaries: &[("TSSR (tssr)", &summary), ("ceiling", &summary)],
            rows: &rows,
            ceiling: &rows[..2],
            scenes: &scenes,
            pngs,
        })
    }

    /// The contents of every `<script type="application/json" class="scene">` block.
    fn scenes(page: &str) -> Vec<&str> {
        let open = "<script type=\"application/json\" class=\"scene\">";
        page.split(open).skip(1).map(|s| &s[..s.find("</script>").unwrap()]).collect()
    }

    #[test]
    fn the_page_has_sortable_tables_and_the_scripts() {
        let p = sample(true);
        assert!(p.starts_with("<!doctype html>"));
        assert!(p.contains("<table class=\"sortable\" id=\"summary-table\">"), "summary table");
        assert!(p.contains("<table class=\"sortable\" id=\"mesh-table\" data-orders=\"case-list\">"), "mesh table");
        assert!(p.contains("<th title=\"F1 at τ = 0.02\">F1</th>"));
        assert_eq!(p.matches("<tr data-case=").count(), 3, "a row per mesh");
        assert!(p.contains("<td data-v=\"0.75\">0.7500</td>"), "numbers sort by their value");
        assert!(p.contains("<td data-v=\"\">—</td>"), "a missing value sorts last");
        assert!(p.contains("<td class=\"bad\" data-v=\"0\">0</td>"), "an empty output stands out");
        // The scripts are inline, three.js before the viewer; none loads anything (the library's one
        // URL is the XHTML namespace).
        let three = p.find("var THREE=").expect("three.js in the page");
        assert!(p.contains("querySelectorAll('table.sortable')") && p.find("new THREE.WebGLRenderer") > Some(three));
        let ours = p.replace(THREE_JS, "");
        assert!(!ours.contains("<script src") && !ours.contains("http://") && !ours.contains("https://"));
        assert!(!p.contains("<link") && !p.contains("import(") && !p.contains("fetch("));
        assert!(!p.contains("{{"), "every marker filled");
        assert_eq!(p.matches("<script").count(), p.matches("</script>").count());
        assert!(p.contains("id=\"opt-png\"") && p.contains("src=\"shape000_box.png\""));
        let no_png = sample(false);
        assert!(!no_png.contains("<img") && !no_png.contains("id=\"opt-png\""));
    }

    #[test]
    fn every_case_embeds_valid_scene_json() {
        let p = sample(true);
        let blocks = scenes(&p);
        assert_eq!(blocks.len(), 3);
        for (i, b) in blocks.iter().enumerate() {
            let v: serde_json::Value = serde_json::from_str(b).unwrap_or_else(|e| panic!("case {i}: {e}"));
            assert_eq!(v["v"], 1);
            assert!(v["points"]["n"].as_u64().unwrap() > 0);
            assert_eq!(v["gt"]["nf"], 4);
            assert!(p.contains(&format!("<section class=\"case\" id=\"case-{i}\">")));
        }
        for item in ["points", "gen", "gt"] {
            assert_eq!(p.matches(&format!("<canvas width=\"280\" height=\"280\" data-item=\"{item}\"")).count(), 3);
        }
        // Every case here has a ground truth: its generated view can flip to it.
        assert_eq!(p.matches("<button type=\"button\" class=\"flip\"").count(), 3);
    }

    #[test]
    fn an_empty_output_still_makes_a_page() {
        let p = sample(true);
        let v: serde_json::Value = serde_json::from_str(scenes(&p)[1]).unwrap();
        assert_eq!(v["gen"]["nf"], 0);
        assert!(p.contains("generated: empty output (0/4 faces)"));
        assert!(p.contains("<span class=\"empty-note\">empty output</span>"));
        // No ceiling row for the third case: its cell is missing, not a panic.
        assert_eq!(p.matches("<dt>ceiling F1</dt>").count(), 2);
        // Nothing at all: still a page.
        let s = tssr_model::summarize(&[]);
        let empty = page(&Page {
            title: "t",
            settings: "",
            note: "",
            summaries: &[("m", &s)],
            rows: &[],
            ceiling: &[],
            scenes: &[],
            pngs: false,
        });
        assert!(empty.contains("id=\"mesh-table\"") && empty.ends_with("</html>\n"));
        let cloud = PointCloud::new(vec![], None).unwrap();
        assert!(Scene::new(&cloud, &Mesh::empty(), None).json.contains("\"points\":null"));
    }

    #[test]
    fn html_in_names_and_titles_is_escaped() {
        let p = sample(true);
        assert!(!p.contains("<b>bad"), "a name's markup never reaches the page");
        assert!(p.contains("&lt;b&gt;bad &amp; &quot;odd&quot; &#39;name&#39;&lt;/b&gt;"));
        assert!(p.contains("<title>TSSR &lt;test&gt; on validation:3</title>"));
        // The PNG's file name is a URL, then an attribute.
        assert!(p.contains("src=\"%3Cb%3Ebad%20%26%20%22odd%22%20%27name%27%3C%2Fb%3E.png\""));
        assert_eq!(script_json("{\"a\":\"</script>\"}"), "{\"a\":\"\\u003c/script>\"}");
        let v: serde_json::Value = serde_json::from_str(&script_json("{\"a\":\"</script>\"}")).unwrap();
        assert_eq!(v["a"], "</script>");
    }

    #[test]
    fn the_vendored_three_is_safe_inline_and_licensed() {
        // Inline in a <script>: nothing may end it or open an HTML comment (script data's escapes).
        let lower = THREE_JS.to_ascii_lowercase();
        assert!(!lower.contains("</script") && !lower.contains("<!--") && !lower.contains("<script"));
        // The MIT licence travels with the copy (the page).
        let licence = include_str!("vendor/three/LICENSE");
        assert!(THREE_JS.starts_with("/*! three.js ") && THREE_JS.contains(licence.trim_end()));
        assert!(THREE_JS.contains("OrbitControls") && THREE_JS.contains("WebGLRenderer"));
    }

    #[test]
    fn markers_are_filled_once() {
        assert_eq!(fill("a {{x}} b {{y}} {{z}} {{", &[("x", "{{y}}"), ("y", "2")]), "a {{y}} b 2 {{z}} {{");
    }
}
