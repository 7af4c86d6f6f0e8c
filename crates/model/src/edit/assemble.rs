//! An edit's output mesh: the kept faces exactly as the input had them (its vertices, its face
//! order and corner order), then the new faces decoded from the sampler's tokens, whose vertices
//! reuse the kept vertex whose grid cell they fall on.

use std::collections::HashMap;

use tssr_mesh::tokenizer::{collinear, detokenize, Convention, DecodeOptions, Frame, TokenSeq, Vocab};
use tssr_mesh::topology::keep_manifold_edges_after;
use tssr_mesh::{geom, Mesh};

use crate::error::Result;
use crate::tssr::canvas::{Canvas, Slot};

/// The output of [`assemble`].
pub(super) struct Assembled {
    /// Kept faces first (input order), then the new ones; kept vertices first, bit for bit.
    pub mesh: Mesh,
    /// New faces dropped because their vertices merged (welding, or two corners on one kept vertex),
    /// they lie on a line of the grid, or, when decoded, they repeated another new face.
    pub collapsed: usize,
    /// New faces dropped because they would give an edge a third face or repeat a face (kept faces
    /// count first).
    pub non_manifold_dropped: usize,
}

/// The grid cells around `cell` within `radius` bins (Chebyshev), nearest first: by Chebyshev
/// distance, then squared distance, then cell order.
fn neighbourhood(cell: [u32; 3], radius: u32, bins: u32) -> Vec<[u32; 3]> {
    let r = radius as i64;
    let mut out: Vec<((i64, i64), [u32; 3])> = Vec::with_capacity((2 * radius as usize + 1).pow(3));
    for dx in -r..=r {
        for dy in -r..=r {
            for dz in -r..=r {
                let d = [dx, dy, dz];
                let c: Vec<i64> = (0..3).map(|a| cell[a] as i64 + d[a]).collect();
                if c.iter().all(|&v| (0..bins as i64).contains(&v)) {
                    let cheb = d.iter().map(|v| v.abs()).max().unwrap_or(0);
                    out.push(((cheb, d.iter().map(|v| v * v).sum()), [c[0] as u32, c[1] as u32, c[2] as u32]));
                }
            }
        }
    }
    out.sort_unstable();
    out.into_iter().map(|(_, c)| c).collect()
}

/// Assemble `kept` (the kept faces with only their vertices, in the input's coordinates) and the new
/// slots of `canvas` as sampled in `tokens`. The new faces are detokenized alone with `decode` (as
/// generate decodes), each of their vertices within `decode.weld` bins of a kept vertex's cell becomes the
/// nearest such kept vertex, and new faces that then collapse (a repeated corner, or collinear on
/// the grid), repeat a face or give an edge a third face are dropped.
pub(super) fn assemble(
    kept: &Mesh,
    frame: &Frame,
    vocab: Vocab,
    tokens: &TokenSeq,
    canvas: &Canvas,
    decode: DecodeOptions,
) -> Result<Assembled> {
    let new_tokens: Vec<u32> =
        canvas.slots().iter().zip(tokens.faces()).filter(|(s, _)| **s == Slot::New).flat_map(|(_, f)| *f).collect();
    let decoded = detokenize(&new_tokens, vocab, &decode);

    // The kept vertex of each grid cell (the first one, where the input has several in a cell).
    let mut kept_at: HashMap<[u32; 3], u32> = HashMap::with_capacity(kept.num_vertices());
    for (i, &v) in kept.vertices().iter().enumerate() {
        kept_at.entry(Convention::Tssr.quantize(frame, vocab, geom::to64(v))).or_insert(i as u32);
    }
    let mut vertices = kept.vertices().to_vec();
    // The grid cell of every output vertex, for the collinearity rule.
    let mut cells: Vec<[u32; 3]> =
        kept.vertices().iter().map(|&v| Convention::Tssr.quantize(frame, vocab, geom::to64(v))).collect();
    let index: Vec<u32> = decoded
        .vertices()
        .iter()
        .map(|&u| {
            let cell = u.map(|c| vocab.quantize(c as f64));
            match neighbourhood(cell, decode.weld, vocab.bins()).iter().find_map(|c| kept_at.get(c)) {
                Some(&i) => i,
                None => {
                    vertices.push(geom::to32(frame.from_unit(geom::to64(u))));
                    cells.push(cell);
                    (vertices.len() - 1) as u32
                }
            }
        })
        .collect();

    let mut faces = kept.faces().to_vec();
    let mut collapsed = canvas.new_faces() - decoded.num_faces();
    for f in decoded.faces() {
        let g = f.map(|i| index[i as usize]);
        let [a, b, c] = g.map(|i| cells[i as usize]);
        if g[0] == g[1] || g[1] == g[2] || g[0] == g[2] || collinear(a, b, c) {
            collapsed += 1;
        } else {
            faces.push(g);
        }
    }
    let (mesh, non_manifold_dropped) = keep_manifold_edges_after(&Mesh::new(vertices, faces)?, kept.num_faces());
    Ok(Assembled { mesh, collapsed, non_manifold_dropped })
}
