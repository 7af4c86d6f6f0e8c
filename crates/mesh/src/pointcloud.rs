//! Point clouds: area-uniform surface samples with face normals, farthest-point down-sampling.

use crate::error::{MeshError, Result};

/// Points with one unit normal each (zero where unknown).
///
/// Invariant: `points.len() == normals.len()`, every value finite.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
}

impl PointCloud {
    /// Build a point cloud; `normals` may be `None` (stored as zeros).
    pub fn new(points: Vec<[f32; 3]>, normals: Option<Vec<[f32; 3]>>) -> Result<PointCloud> {
        let normals = normals.unwrap_or_else(|| vec![[0.0; 3]; points.len()]);
        if normals.len() != points.len() {
            return Err(MeshError::Invalid(format!("{} points but {} normals", points.len(), normals.len())));
        }
        for (index, v) in points.iter().chain(normals.iter()).enumerate() {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(MeshError::NonFinite { index: index % points.len().max(1), value: *v });
            }
        }
        Ok(PointCloud { points, normals })
    }
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }
    pub fn normals(&self) -> &[[f32; 3]] {
        &self.normals
    }
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// True when at least one normal is non-zero.
    pub fn has_normals(&self) -> bool {
        self.normals.iter().any(|n| n.iter().any(|&c| c != 0.0))
    }
}
