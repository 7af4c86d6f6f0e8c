//! A training batch: GT token sequences padded to a common length, their point clouds and the
//! shared-vertex groups of the connection loss, flattened over the batch.

use candle_core::{Device, Tensor};
use tssr_mesh::tokenizer::{TokenSeq, Vocab};
use tssr_mesh::PointCloud;

use crate::error::{ModelError, Result};

/// Shared-vertex groups over a whole batch (method.md §1.8): member `m` is the corner starting at flat
/// token index `offsets[m]` (in the `[B·S]` layout) and belongs to group `gid[m]`, of `counts[g]` members.
#[derive(Clone, Debug, Default)]
pub struct Groups {
    /// Per member: flat token index of its corner's first token.
    pub offsets: Vec<u32>,
    /// Per member: its group.
    pub gid: Vec<u32>,
    /// Per group: its member count.
    pub counts: Vec<u32>,
}

/// Sequences padded with `[PAD]` to the longest, plus per-item point clouds `[B, P, 6]`.
#[derive(Clone, Debug)]
pub struct Batch {
    /// B: items in the batch.
    pub b: usize,
    /// Tokens per item (9 × the largest face count).
    pub s: usize,
    /// `[B·S]` GT ids, `[PAD]` on padding.
    pub x1: Vec<u32>,
    /// `[B·S]`: false on padding.
    pub valid: Vec<bool>,
    /// `[B, P, 6]`: xyz and normal.
    pub points: Tensor,
    /// Shared-vertex groups of the connection loss.
    pub groups: Groups,
}

impl Batch {
    /// Build a batch. Every point cloud must have the same number of points.
    pub fn new(items: &[(&TokenSeq, &PointCloud)], vocab: Vocab, device: &Device) -> Result<Batch> {
        if items.is_empty() {
            return Err(ModelError::Input("empty batch".into()));
        }
        let s = items.iter().map(|(t, _)| t.len()).max().unwrap_or(0);
        if s == 0 {
            return Err(ModelError::Input("every sequence in the batch is empty".into()));
        }
        let p = items[0].1.len();
        let b = items.len();
        let mut x1 = vec![vocab.pad(); b * s];
        let mut valid = vec![false; b * s];
        let mut pts = Vec::with_capacity(b * p * 6);
        let mut groups = Groups::default();
        for (i, (seq, cloud)) in items.iter().enumerate() {
            if cloud.len() != p {
                return Err(ModelError::Input(format!("point clouds differ in size: {} and {p}", cloud.len())));
            }
            if let Some(&bad) = seq.as_slice().iter().find(|&&t| !vocab.is_coord(t)) {
                return Err(ModelError::Input(format!(
                    "item {i}: GT token {bad} is not a coordinate (V = {})",
                    vocab.bins()
                )));
            }
            x1[i * s..i * s + seq.len()].copy_from_slice(seq.as_slice());
            valid[i * s..i * s + seq.len()].iter_mut().for_each(|v| *v = true);
            for (q, n) in cloud.points().iter().zip(cloud.normals()) {
                pts.extend_from_slice(q);
                pts.extend_from_slice(n);
            }
            for members in seq.shared_vertex_groups().iter() {
                let g = groups.counts.len() as u32;
                groups.counts.push(members.len() as u32);
                for &o in members {
                    groups.offsets.push((i * s) as u32 + o);
                    groups.gid.push(g);
                }
            }
        }
        Ok(Batch { b, s, x1, valid, points: Tensor::from_vec(pts, (b, p, 6), device)?, groups })
    }

    /// Whether any position is padding.
    pub fn has_padding(&self) -> bool {
        self.valid.iter().any(|v| !v)
    }

    /// `[B, S]` u8 key-padding mask (1 = real), or `None` without padding.
    pub fn valid_mask(&self, device: &Device) -> Result<Option<Tensor>> {
        if !self.has_padding() {
            return Ok(None);
        }
        let v: Vec<u8> = self.valid.iter().map(|&v| v as u8).collect();
        Ok(Some(Tensor::from_vec(v, (self.b, self.s), device)?))
    }

    /// Number of real tokens.
    pub fn real_tokens(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }
}
