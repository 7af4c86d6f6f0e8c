//! glTF 2.0, JSON (`.gltf`) and binary (`.glb`).
//!
//! The JSON is read into the `gltf` crate's schema types; the GLB container, buffers and accessors
//! are read here, with every offset, length, count and index checked (the `gltf` crate's own
//! readers slice and index unchecked, and its validation pass can panic on a bad accessor index).
//!
//! The meshes drawn by the default scene (or by every scene when there is no default; by every root
//! node when there are no scenes; every mesh as it is when there are not even nodes) are gathered,
//! each instance placed by the composed transforms of its node and the node's ancestors. Triangle
//! lists, strips and fans are read, indexed or not; points and lines are skipped. Instances whose
//! transform mirrors (negative determinant) get their triangles flipped, so that front faces stay
//! front faces. Sparse accessors and quantized (integer) positions are supported; Draco and meshopt
//! compression are not.

use std::borrow::Cow;
use std::io::{self, Write};
use std::path::{Component, Path, PathBuf};

use base64::Engine as _;
use gltf::json;
use json::accessor::{ComponentType, GenericComponentType, Type};
use json::mesh::{Mode, Semantic};
use json::validation::Checked;

use super::{foreign_magic, parse_error, parse_error_hinted, Format};
use crate::error::{MeshError, Result};
use crate::mesh::Mesh;

/// The most vertices a scene may put together (instancing can multiply a small file's content).
const MAX_VERTICES: usize = 1 << 26;

/// Required extensions that change how geometry is stored or placed, which this reader cannot do.
const UNSUPPORTED_EXTENSIONS: &[&str] =
    &["KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression", "EXT_mesh_gpu_instancing"];

type Mat4 = [[f64; 4]; 4];
const IDENTITY: Mat4 = [[1., 0., 0., 0.], [0., 1., 0., 0.], [0., 0., 1., 0.], [0., 0., 0., 1.]];

/// Parse a `.gltf` or `.glb` file. A `.gltf` may also be binary; a `.glb` must be.
pub(super) fn parse(bytes: &[u8], format: Format, base_dir: Option<&Path>) -> Result<Mesh> {
    let err = |detail: std::fmt::Arguments| parse_error(format, detail);
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        split_glb(bytes, format)?
    } else if let Some(what) = foreign_magic(bytes, format) {
        return Err(err(format_args!("the content is {what}")));
    } else if format == Format::Glb {
        return Err(parse_error_hinted(format, bytes, "does not start with the GLB signature `glTF`"));
    } else {
        (bytes, None)
    };
    let root: json::Root = json::deserialize::from_slice(json_bytes).map_err(|e| {
        if let Ok(value) = json::deserialize::from_slice::<serde_json::Value>(json_bytes) {
            if let Some(v) = value.pointer("/asset/version").and_then(|v| v.as_str()) {
                if !v.starts_with("2.") {
                    return err(format_args!("glTF version {v} is not supported (2.0 is)"));
                }
            }
            return err(format_args!("the JSON is not glTF 2.0: {e}"));
        }
        parse_error_hinted(format, json_bytes, format_args!("invalid JSON: {e}"))
    })?;
    if !root.asset.version.starts_with("2.") {
        return Err(err(format_args!("glTF version {} is not supported (2.0 is)", root.asset.version)));
    }
    if let Some(ext) = root.extensions_required.iter().find(|e| UNSUPPORTED_EXTENSIONS.contains(&e.as_str())) {
        return Err(err(format_args!("the file requires the extension {ext}, which is not supported")));
    }
    let buffers = load_buffers(&root, bin, base_dir, format)?;
    let reader = Reader { root: &root, buffers, format };
    reader.scene_mesh()
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Split a GLB into its JSON chunk and its optional BIN chunk.
fn split_glb(bytes: &[u8], format: Format) -> Result<(&[u8], Option<&[u8]>)> {
    let err = |detail: std::fmt::Arguments| parse_error(format, detail);
    let (Some(version), Some(length)) = (u32_at(bytes, 4), u32_at(bytes, 8)) else {
        return Err(err(format_args!("the file has {} bytes, less than the 12-byte GLB header", bytes.len())));
    };
    if version != 2 {
        return Err(err(format_args!("GLB version {version} is not supported (2 is)")));
    }
    let length = length as usize;
    if length > bytes.len() {
        return Err(err(format_args!(
            "the GLB header says {length} bytes, but the file has {} (truncated?)",
            bytes.len()
        )));
    }
    if length < 12 {
        return Err(err(format_args!("the GLB header gives a length of {length} bytes, less than the header itself")));
    }
    let data = &bytes[12..length];
    let (mut json, mut bin) = (None, None);
    let mut pos = 0usize;
    while pos < data.len() {
        let (Some(chunk_len), Some(kind)) = (u32_at(data, pos), data.get(pos + 4..pos + 8)) else {
            return Err(err(format_args!("truncated chunk header at byte {}", 12 + pos)));
        };
        let start = pos + 8;
        let end = start.saturating_add(chunk_len as usize);
        let name = String::from_utf8_lossy(kind).trim_end_matches('\0').to_string();
        let Some(chunk) = data.get(start..end) else {
            return Err(err(format_args!(
                "the {name:?} chunk at byte {} declares {chunk_len} bytes, but only {} follow (truncated?)",
                12 + pos,
                data.len() - start
            )));
        };
        match kind {
            b"JSON" if json.is_none() && pos == 0 => json = Some(chunk),
            _ if pos == 0 => return Err(err(format_args!("the first chunk is {name:?}, not \"JSON\""))),
            b"BIN\0" if bin.is_none() => bin = Some(chunk),
            _ => {} // unknown chunks are skipped, as the specification says
        }
        pos = end;
    }
    match json {
        Some(json) => Ok((json, bin)),
        None => Err(err(format_args!("the file has no JSON chunk"))),
    }
}

fn load_buffers<'a>(
    root: &json::Root,
    bin: Option<&'a [u8]>,
    base_dir: Option<&Path>,
    format: Format,
) -> Result<Vec<Cow<'a, [u8]>>> {
    let err = |detail: std::fmt::Arguments| parse_error(format, detail);
    let mut buffers = Vec::with_capacity(root.buffers.len());
    for (i, buffer) in root.buffers.iter().enumerate() {
        let data: Cow<[u8]> = match buffer.uri.as_deref() {
            None if i == 0 => Cow::Borrowed(
                bin.ok_or_else(|| err(format_args!("buffer 0 has no uri, and there is no GLB binary chunk")))?,
            ),
            None => return Err(err(format_args!("buffer {i} has no uri"))),
            Some(uri) if uri.starts_with("data:") => {
                Cow::Owned(decode_data_uri(uri).map_err(|e| err(format_args!("buffer {i}: {e}")))?)
            }
            Some(uri) => {
                let rel = relative_path(uri).map_err(|e| err(format_args!("buffer {i}: {e}")))?;
                let Some(dir) = base_dir else {
                    return Err(err(format_args!(
                        "buffer {i} is in the external file {uri:?}, and no folder was given to look it up"
                    )));
                };
                let path = dir.join(&rel);
                Cow::Owned(
                    std::fs::read(&path)
                        .map_err(|e| err(format_args!("buffer {i}: cannot read {}: {e}", path.display())))?,
                )
            }
        };
        let declared = buffer.byte_length.0;
        if (data.len() as u64) < declared {
            return Err(err(format_args!("buffer {i} declares {declared} bytes, but has {}", data.len())));
        }
        buffers.push(match data {
            Cow::Borrowed(d) => Cow::Borrowed(&d[..declared as usize]),
            Cow::Owned(mut d) => {
                d.truncate(declared as usize);
                Cow::Owned(d)
            }
        });
    }
    Ok(buffers)
}

/// The bytes of a base64 `data:` URI.
fn decode_data_uri(uri: &str) -> std::result::Result<Vec<u8>, String> {
    let Some((head, payload)) = uri.split_once(',') else {
        return Err("the data URI has no `,`".into());
    };
    if !head.ends_with(";base64") {
        return Err("only base64 data URIs are supported".into());
    }
    let engine = base64::engine::GeneralPurpose::new(
        &base64::alphabet::STANDARD,
        base64::engine::GeneralPurposeConfig::new()
            .with_decode_padding_mode(base64::engine::DecodePaddingMode::Indifferent),
    );
    engine.decode(payload.trim()).map_err(|e| format!("bad base64 in the data URI: {e}"))
}

/// The relative path of an external buffer URI: percent-decoded, and refused when absolute, with a
/// scheme, or going above the glTF file's folder.
fn relative_path(uri: &str) -> std::result::Result<PathBuf, String> {
    let bytes = uri.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        match (bytes[i], bytes.get(i + 1).copied().and_then(hex), bytes.get(i + 2).copied().and_then(hex)) {
            (b'%', Some(h), Some(l)) => {
                decoded.push((h * 16 + l) as u8);
                i += 3;
            }
            (b, _, _) => {
                decoded.push(b);
                i += 1;
            }
        }
    }
    let s = String::from_utf8(decoded).map_err(|_| format!("the uri {uri:?} is not UTF-8 once decoded"))?;
    let has_scheme = s.split_once(':').is_some_and(|(scheme, _)| {
        !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
    });
    if has_scheme || s.starts_with('/') || s.starts_with('\\') {
        return Err(format!("the uri {uri:?} is not a relative file path"));
    }
    let path = PathBuf::from(s.replace('\\', "/"));
    let mut depth = 0i32;
    for c in path.components() {
        match c {
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir => {
                depth -= 1;
                if depth < 0 {
                    return Err(format!("the uri {uri:?} points outside the glTF file's folder"));
                }
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(format!("the uri {uri:?} is not a relative file path"));
            }
        }
    }
    if depth == 0 {
        return Err(format!("the uri {uri:?} names no file"));
    }
    Ok(path)
}

/// One primitive, ready to instance: its positions and triangles.
struct Primitive {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

struct Reader<'a> {
    root: &'a json::Root,
    buffers: Vec<Cow<'a, [u8]>>,
    format: Format,
}

impl Reader<'_> {
    fn err(&self, detail: impl std::fmt::Display) -> MeshError {
        parse_error(self.format, detail)
    }

    /// The mesh instances (mesh index, transform) to draw.
    fn instances(&self) -> Result<Vec<(usize, Mat4)>> {
        let root = self.root;
        let roots: Vec<Vec<usize>> = if let Some(s) = root.scene {
            let scene = root.scenes.get(s.value()).ok_or_else(|| {
                self.err(format_args!("the default scene is {}, but there are {} scenes", s.value(), root.scenes.len()))
            })?;
            vec![scene.nodes.iter().map(|n| n.value()).collect()]
        } else if !root.scenes.is_empty() {
            root.scenes.iter().map(|s| s.nodes.iter().map(|n| n.value()).collect()).collect()
        } else if !root.nodes.is_empty() {
            let mut is_child = vec![false; root.nodes.len()];
            for c in root.nodes.iter().flat_map(|n| n.children.iter().flatten()) {
                if let Some(flag) = is_child.get_mut(c.value()) {
                    *flag = true;
                }
            }
            vec![(0..root.nodes.len()).filter(|&i| !is_child[i]).collect()]
        } else {
            return Ok((0..root.meshes.len()).map(|m| (m, IDENTITY)).collect());
        };
        let mut instances = Vec::new();
        for scene_roots in roots {
            let mut visited = vec![false; root.nodes.len()];
            let mut stack: Vec<(usize, Mat4)> = scene_roots.iter().rev().map(|&r| (r, IDENTITY)).collect();
            while let Some((index, parent)) = stack.pop() {
                let node = root.nodes.get(index).ok_or_else(|| {
                    self.err(format_args!("a scene refers to node {index}, but there are {} nodes", root.nodes.len()))
                })?;
                if std::mem::replace(&mut visited[index], true) {
                    return Err(self.err(format_args!(
                        "node {index} is reached twice in one scene (the node hierarchy must be a tree)"
                    )));
                }
                let m = mul(&parent, &local_transform(node));
                if let Some(mesh) = node.mesh {
                    instances.push((mesh.value(), m));
                }
                stack.extend(node.children.iter().flatten().rev().map(|c| (c.value(), m)));
            }
        }
        Ok(instances)
    }

    /// Every drawn instance of every triangle primitive, in one mesh.
    fn scene_mesh(&self) -> Result<Mesh> {
        let instances = self.instances()?;
        let mut cache: Vec<Option<Vec<Primitive>>> = (0..self.root.meshes.len()).map(|_| None).collect();
        let mut vertices: Vec<[f32; 3]> = Vec::new();
        let mut faces: Vec<[u32; 3]> = Vec::new();
        for (mesh, m) in instances {
            let slot = cache.get_mut(mesh).ok_or_else(|| {
                self.err(format_args!("a node refers to mesh {mesh}, but there are {} meshes", self.root.meshes.len()))
            })?;
            if slot.is_none() {
                *slot = Some(self.mesh_primitives(mesh)?);
            }
            let flip = det3(&m) < 0.0;
            let identity = m == IDENTITY;
            for p in slot.iter().flatten() {
                if vertices.len() + p.positions.len() > MAX_VERTICES {
                    return Err(self.err(format_args!("the scene has more than {MAX_VERTICES} vertices")));
                }
                let base = vertices.len() as u32;
                if identity {
                    vertices.extend_from_slice(&p.positions);
                } else {
                    vertices.extend(p.positions.iter().map(|&v| transform(&m, v)));
                }
                faces.extend(p.triangles.iter().map(|t| {
                    let [a, b, c] = t.map(|i| i + base);
                    if flip {
                        [a, c, b]
                    } else {
                        [a, b, c]
                    }
                }));
            }
        }
        Mesh::new(vertices, faces)
    }

    /// The triangle primitives of a mesh.
    fn mesh_primitives(&self, mesh: usize) -> Result<Vec<Primitive>> {
        let Some(m) = self.root.meshes.get(mesh) else {
            return Err(self.err(format_args!("mesh {mesh} does not exist")));
        };
        let mut out = Vec::new();
        for (pi, p) in m.primitives.iter().enumerate() {
            let what = |detail: std::fmt::Arguments| self.err(format_args!("mesh {mesh}, primitive {pi}: {detail}"));
            let mode = match p.mode {
                Checked::Valid(mode @ (Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan)) => mode,
                Checked::Valid(_) => continue,
                Checked::Invalid => return Err(what(format_args!("unknown primitive mode"))),
            };
            let Some(pos) = p.attributes.get(&Checked::Valid(Semantic::Positions)) else {
                return Err(what(format_args!("no POSITION attribute")));
            };
            let positions: Vec<[f32; 3]> = self
                .accessor::<3>(pos.value(), "POSITION", Type::Vec3, |c, _| c != ComponentType::U32)?
                .into_iter()
                .map(|v| v.map(|c| c as f32))
                .collect();
            let n = positions.len();
            let indices: Vec<u32> = match p.indices {
                Some(acc) => self
                    .accessor::<1>(acc.value(), "indices", Type::Scalar, |c, normalized| {
                        matches!(c, ComponentType::U8 | ComponentType::U16 | ComponentType::U32) && !normalized
                    })?
                    .into_iter()
                    .map(|[i]| i as u32)
                    .collect(),
                None => (0..n as u32).collect(),
            };
            if let Some(&i) = indices.iter().find(|&&i| i as usize >= n) {
                return Err(what(format_args!("index {i} refers past the {n} vertices of the POSITION accessor")));
            }
            let triangles: Vec<[u32; 3]> = match mode {
                Mode::Triangles => {
                    if !indices.len().is_multiple_of(3) {
                        return Err(what(format_args!("{} indices for triangles, not a multiple of 3", indices.len())));
                    }
                    indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
                }
                Mode::TriangleStrip => indices
                    .windows(3)
                    .enumerate()
                    .map(|(k, w)| if k % 2 == 0 { [w[0], w[1], w[2]] } else { [w[0], w[2], w[1]] })
                    .filter(|[a, b, c]| a != b && b != c && a != c)
                    .collect(),
                _ => match indices.split_first() {
                    Some((&first, rest)) => rest.windows(2).map(|w| [w[0], w[1], first]).collect(),
                    None => Vec::new(),
                },
            };
            out.push(Primitive { positions, triangles });
        }
        Ok(out)
    }

    /// The bytes of a buffer view, and its stride.
    fn view(&self, index: usize) -> Result<(&[u8], Option<usize>)> {
        let views = &self.root.buffer_views;
        let view = views
            .get(index)
            .ok_or_else(|| self.err(format_args!("bufferView {index} does not exist ({} views)", views.len())))?;
        let b = view.buffer.value();
        let buffer = self
            .buffers
            .get(b)
            .ok_or_else(|| self.err(format_args!("bufferView {index} refers to buffer {b}, which does not exist")))?;
        let start = view.byte_offset.map_or(0, |o| o.0);
        let end = start.saturating_add(view.byte_length.0);
        if end > buffer.len() as u64 {
            return Err(self.err(format_args!(
                "bufferView {index} (bytes {start}..{end}) runs past the end of buffer {b} ({} bytes)",
                buffer.len()
            )));
        }
        Ok((&buffer[start as usize..end as usize], view.byte_stride.map(|s| s.0)))
    }

    /// Read accessor `index` of type `ty` as `f64` components (normalized integers scaled to [0, 1]
    /// or [-1, 1]), with sparse substitution.
    fn accessor<const N: usize>(
        &self,
        index: usize,
        role: &str,
        ty: Type,
        component_ok: impl Fn(ComponentType, bool) -> bool,
    ) -> Result<Vec<[f64; N]>> {
        let what = |detail: std::fmt::Arguments| self.err(format_args!("accessor {index} ({role}): {detail}"));
        let accessors = &self.root.accessors;
        let a = accessors.get(index).ok_or_else(|| {
            self.err(format_args!("{role} accessor {index} does not exist ({} accessors)", accessors.len()))
        })?;
        let Checked::Valid(GenericComponentType(component)) = a.component_type else {
            return Err(what(format_args!("unknown componentType")));
        };
        match a.type_ {
            Checked::Valid(t) if t == ty => {}
            Checked::Valid(t) => return Err(what(format_args!("type {t:?}, expected {ty:?}"))),
            Checked::Invalid => return Err(what(format_args!("unknown type"))),
        }
        if !component_ok(component, a.normalized) {
            return Err(what(format_args!(
                "component type {component:?} (normalized: {}) is not allowed",
                a.normalized
            )));
        }
        let size = component.size() * N;
        let count = a.count.0;
        let mut out: Vec<[f64; N]>;
        match a.buffer_view {
            Some(v) => {
                let (data, stride) = self.view(v.value())?;
                let stride = stride.unwrap_or(size);
                if stride < size {
                    return Err(what(format_args!(
                        "bufferView {} has a stride of {stride} bytes, less than {size}",
                        v.value()
                    )));
                }
                let offset = a.byte_offset.map_or(0, |o| o.0);
                let needed = match count {
                    0 => 0,
                    c => (c - 1).saturating_mul(stride as u64).saturating_add(offset).saturating_add(size as u64),
                };
                if needed > data.len() as u64 {
                    return Err(what(format_args!(
                        "{count} elements of {size} bytes (stride {stride}, offset {offset}) need {needed} bytes, \
                         but bufferView {} has {}",
                        v.value(),
                        data.len()
                    )));
                }
                out = Vec::with_capacity(count as usize);
                for k in 0..count as usize {
                    let at = offset as usize + k * stride;
                    let e = element(data, at, component, a.normalized)
                        .ok_or_else(|| what(format_args!("out of bounds")))?;
                    out.push(e);
                }
            }
            None => {
                // All zeros, to be replaced by sparse values: cap by the size of the data there is.
                let available: u64 = self.buffers.iter().map(|b| b.len() as u64).sum();
                if count.saturating_mul(size as u64) > available {
                    return Err(what(format_args!(
                        "{count} elements without a bufferView are more than the {available} bytes of buffers justify"
                    )));
                }
                out = vec![[0.0; N]; count as usize];
            }
        }
        if let Some(sparse) = &a.sparse {
            let n = sparse.count.0;
            if n > count {
                return Err(what(format_args!("{n} sparse values for {count} elements")));
            }
            let Checked::Valid(json::accessor::IndexComponentType(index_type)) = sparse.indices.component_type else {
                return Err(what(format_args!("unknown sparse index componentType")));
            };
            if !matches!(index_type, ComponentType::U8 | ComponentType::U16 | ComponentType::U32) {
                return Err(what(format_args!("sparse indices of type {index_type:?}")));
            }
            let (idata, _) = self.view(sparse.indices.buffer_view.value())?;
            let (vdata, _) = self.view(sparse.values.buffer_view.value())?;
            let (ioff, voff) = (sparse.indices.byte_offset.0, sparse.values.byte_offset.0);
            let isize = index_type.size() as u64;
            if n.saturating_mul(isize).saturating_add(ioff) > idata.len() as u64
                || n.saturating_mul(size as u64).saturating_add(voff) > vdata.len() as u64
            {
                return Err(what(format_args!("the {n} sparse indices or values run past their bufferViews")));
            }
            for k in 0..n as usize {
                let at = ioff as usize + k * isize as usize;
                let [i] =
                    element::<1>(idata, at, index_type, false).ok_or_else(|| what(format_args!("out of bounds")))?;
                let v = element(vdata, voff as usize + k * size, component, a.normalized)
                    .ok_or_else(|| what(format_args!("out of bounds")))?;
                let slot = out
                    .get_mut(i as usize)
                    .ok_or_else(|| what(format_args!("sparse index {i} is past the {count} elements")))?;
                *slot = v;
            }
        }
        Ok(out)
    }
}

/// One element of `N` components of type `c` at byte `at` of `data`; `None` if out of bounds.
fn element<const N: usize>(data: &[u8], at: usize, c: ComponentType, normalized: bool) -> Option<[f64; N]> {
    let size = c.size();
    let bytes = data.get(at..at.checked_add(size * N)?)?;
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        let b = &bytes[k * size..(k + 1) * size];
        *o = match c {
            ComponentType::I8 => {
                let v = b[0] as i8 as f64;
                if normalized {
                    (v / 127.0).max(-1.0)
                } else {
                    v
                }
            }
            ComponentType::U8 => b[0] as f64 / if normalized { 255.0 } else { 1.0 },
            ComponentType::I16 => {
                let v = i16::from_le_bytes([b[0], b[1]]) as f64;
                if normalized {
                    (v / 32767.0).max(-1.0)
                } else {
                    v
                }
            }
            ComponentType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64 / if normalized { 65535.0 } else { 1.0 },
            ComponentType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            ComponentType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        };
    }
    Some(out)
}

/// A node's own transform (column-major): its matrix, or translation * rotation * scale.
fn local_transform(node: &json::Node) -> Mat4 {
    if let Some(m) = node.matrix {
        let mut out = [[0.0; 4]; 4];
        for (c, col) in out.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v = m[c * 4 + r] as f64;
            }
        }
        return out;
    }
    let t = node.translation.unwrap_or([0.0; 3]).map(|v| v as f64);
    let s = node.scale.unwrap_or([1.0; 3]).map(|v| v as f64);
    let q = node.rotation.map_or([0.0, 0.0, 0.0, 1.0], |q| q.0.map(|v| v as f64));
    let len = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [x, y, z, w] = if len > 0.0 && len.is_finite() { q.map(|v| v / len) } else { [0.0, 0.0, 0.0, 1.0] };
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + z * w), 2.0 * (x * z - y * w)],
        [2.0 * (x * y - z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + x * w)],
        [2.0 * (x * z + y * w), 2.0 * (y * z - x * w), 1.0 - 2.0 * (x * x + y * y)],
    ];
    let mut out = IDENTITY;
    for c in 0..3 {
        for row in 0..3 {
            out[c][row] = r[c][row] * s[c];
        }
    }
    out[3] = [t[0], t[1], t[2], 1.0];
    out
}

fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    if *a == IDENTITY {
        return *b;
    }
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn det3(m: &Mat4) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[2][1] * m[1][2]) - m[1][0] * (m[0][1] * m[2][2] - m[2][1] * m[0][2])
        + m[2][0] * (m[0][1] * m[1][2] - m[1][1] * m[0][2])
}

fn transform(m: &Mat4, v: [f32; 3]) -> [f32; 3] {
    let [x, y, z] = v.map(|c| c as f64);
    let mut out = [0.0f32; 3];
    for (r, o) in out.iter_mut().enumerate() {
        *o = (m[0][r] * x + m[1][r] * y + m[2][r] * z + m[3][r]) as f32;
    }
    out
}

/// A mesh can be written as GLB if it has faces and fits in 32-bit sizes.
pub(super) fn check_writable(mesh: &Mesh) -> Result<()> {
    if mesh.is_empty() {
        return Err(MeshError::Empty);
    }
    let bin = mesh.num_vertices() as u64 * 12 + mesh.num_faces() as u64 * 12;
    if bin > u32::MAX as u64 - (1 << 20) {
        return Err(MeshError::Invalid(format!("the mesh is too large for a GLB file ({bin} bytes of data)")));
    }
    Ok(())
}

/// Write a GLB: one mesh, one indexed triangle primitive, float positions, `u32` indices.
pub(super) fn write_glb(w: &mut dyn Write, mesh: &Mesh) -> io::Result<()> {
    let (n, f) = (mesh.num_vertices(), mesh.num_faces());
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for v in mesh.vertices() {
        for k in 0..3 {
            min[k] = min[k].min(v[k]);
            max[k] = max[k].max(v[k]);
        }
    }
    let (pos_len, idx_len) = (n * 12, f * 12);
    let doc = serde_json::json!({
        "asset": { "version": "2.0", "generator": "tssr" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1, "mode": 4 }] }],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3", "min": min, "max": max },
            { "bufferView": 1, "componentType": 5125, "count": f * 3, "type": "SCALAR" },
        ],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": pos_len, "target": 34962 },
            { "buffer": 0, "byteOffset": pos_len, "byteLength": idx_len, "target": 34963 },
        ],
        "buffers": [{ "byteLength": pos_len + idx_len }],
    });
    let mut json = doc.to_string().into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let bin_len = pos_len + idx_len; // a multiple of 4 already
    let total = 12 + 8 + json.len() + 8 + bin_len;
    let too_big = || io::Error::new(io::ErrorKind::InvalidInput, "the mesh is too large for a GLB file");
    let u32_of = |v: usize| u32::try_from(v).map_err(|_| too_big());
    w.write_all(b"glTF")?;
    w.write_all(&2u32.to_le_bytes())?;
    w.write_all(&u32_of(total)?.to_le_bytes())?;
    w.write_all(&u32_of(json.len())?.to_le_bytes())?;
    w.write_all(b"JSON")?;
    w.write_all(&json)?;
    w.write_all(&u32_of(bin_len)?.to_le_bytes())?;
    w.write_all(b"BIN\0")?;
    for v in mesh.vertices() {
        for c in v {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    for t in mesh.faces() {
        for i in t {
            w.write_all(&i.to_le_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::parse_mesh;
    use serde_json::json;

    fn b64(bytes: &[u8]) -> String {
        format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes))
    }

    fn f32s(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|c| c.to_le_bytes()).collect()
    }

    /// A unit right triangle in the xy plane, indexed (u16), as a glTF JSON with one data-URI buffer;
    /// `nodes` and `scenes` are spliced in.
    fn triangle_gltf(extra: serde_json::Value) -> serde_json::Value {
        let mut bin = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]);
        bin.extend([0u16, 1, 2, 0].iter().flat_map(|i| i.to_le_bytes()));
        let mut doc = json!({
            "asset": { "version": "2.0" },
            "buffers": [{ "uri": b64(&bin), "byteLength": bin.len() }],
            "bufferViews": [
                { "buffer": 0, "byteOffset": 0, "byteLength": 36 },
                { "buffer": 0, "byteOffset": 36, "byteLength": 6 },
            ],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                  "min": [0, 0, 0], "max": [1, 1, 0] },
                { "bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR" },
            ],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
        });
        for (k, v) in extra.as_object().unwrap() {
            doc[k] = v.clone();
        }
        doc
    }

    fn gltf(doc: &serde_json::Value) -> Result<Mesh> {
        parse_mesh(doc.to_string().as_bytes(), Format::Gltf, None)
    }

    fn close(a: [f32; 3], b: [f32; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn node_hierarchy_transforms_and_instancing() {
        // Parent: translate (10, 0, 0), scale 2. Child: rotate 90 degrees about z. A second instance of
        // the same mesh by a column-major matrix (translate (0, 0, 5)); a third node in no scene.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let doc = triangle_gltf(json!({
            "scene": 0,
            "scenes": [{ "nodes": [0, 2] }],
            "nodes": [
                { "translation": [10, 0, 0], "scale": [2, 2, 2], "children": [1] },
                { "rotation": [0, 0, h, h], "mesh": 0 },
                { "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 5, 1], "mesh": 0 },
                { "mesh": 0, "translation": [100, 100, 100] },
            ],
        }));
        let m = gltf(&doc).unwrap();
        assert_eq!(m.num_faces(), 2);
        assert_eq!(m.num_vertices(), 6);
        let v = m.vertices();
        // Rotation maps (1,0,0) to (0,1,0) and (0,1,0) to (-1,0,0); then scale 2 and translate.
        assert!(close(v[0], [10., 0., 0.]));
        assert!(close(v[1], [10., 2., 0.]), "{:?}", v[1]);
        assert!(close(v[2], [8., 0., 0.]), "{:?}", v[2]);
        assert_eq!(&v[3..], &[[0., 0., 5.], [1., 0., 5.], [0., 1., 5.]]);
        assert!(m.face_normal(0)[2] > 0.99 && m.face_normal(1)[2] > 0.99);
    }

    #[test]
    fn scene_choice() {
        let nodes = json!([{ "mesh": 0 }, { "mesh": 0, "translation": [0, 0, 1] }, { "children": [1] }]);
        // No default scene: every scene.
        let doc = triangle_gltf(json!({ "scenes": [{ "nodes": [0] }, { "nodes": [2] }], "nodes": nodes }));
        assert_eq!(gltf(&doc).unwrap().num_faces(), 2);
        // No scenes: the root nodes (0 and 2; 1 is a child).
        let doc = triangle_gltf(json!({ "nodes": nodes }));
        let m = gltf(&doc).unwrap();
        assert_eq!(m.num_faces(), 2);
        assert_eq!(m.vertices()[5], [0., 1., 1.]);
        // No nodes at all: every mesh as it is.
        assert_eq!(gltf(&triangle_gltf(json!({}))).unwrap().num_faces(), 1);
    }

    #[test]
    fn mirroring_flips_the_winding() {
        let doc = triangle_gltf(json!({ "nodes": [{ "mesh": 0, "scale": [-1, 1, 1] }] }));
        let m = gltf(&doc).unwrap();
        assert_eq!(m.vertices()[1], [-1., 0., 0.]);
        assert!(m.face_normal(0)[2] > 0.99, "the mirrored triangle still faces +z");
    }

    #[test]
    fn strips_fans_points_and_non_indexed() {
        // A unit square as 4 points, drawn as a strip (0 1 2 3), a fan (0 1 3 2), non-indexed; plus a
        // points primitive, which is skipped.
        let bin = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0., 1., 1., 0.]);
        let fan_bin = f32s(&[0., 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.]);
        let all: Vec<u8> = [bin, fan_bin].concat();
        let doc = json!({
            "asset": { "version": "2.0" },
            "buffers": [{ "uri": b64(&all), "byteLength": all.len() }],
            "bufferViews": [{ "buffer": 0, "byteLength": 48 }, { "buffer": 0, "byteOffset": 48, "byteLength": 48 }],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,0], "max": [1,1,0] },
                { "bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0,0,0], "max": [1,1,0] },
            ],
            "meshes": [{ "primitives": [
                { "attributes": { "POSITION": 0 }, "mode": 5 },
                { "attributes": { "POSITION": 1 }, "mode": 6 },
                { "attributes": { "POSITION": 0 }, "mode": 0 },
            ] }],
        });
        let m = gltf(&doc).unwrap();
        assert_eq!(m.num_faces(), 4);
        assert!((m.total_area() - 2.0).abs() < 1e-9);
        assert!((0..4).all(|f| m.face_normal(f)[2] > 0.99), "strip and fan windings");
        let mut points = doc.clone();
        points["meshes"][0]["primitives"] = json!([{ "attributes": { "POSITION": 0 }, "mode": 0 }]);
        assert!(matches!(gltf(&points), Err(MeshError::Empty)));
    }

    #[test]
    fn sparse_and_quantized() {
        // Base: 3 zero positions (no bufferView); sparse: indices [1, 2] -> (1,0,0), (0,1,0).
        let mut bin: Vec<u8> = [1u8, 2, 0, 0].to_vec();
        bin.extend(f32s(&[1., 0., 0., 0., 1., 0.]));
        // Quantized: normalized u16 positions of the same triangle, scaled by 65535.
        bin.extend([0u16, 0, 0, 0, 65535, 0, 0, 0, 0, 65535, 0, 0].iter().flat_map(|v| v.to_le_bytes()));
        let doc = json!({
            "asset": { "version": "2.0" },
            "extensionsRequired": ["KHR_mesh_quantization"],
            "buffers": [{ "uri": b64(&bin), "byteLength": bin.len() }],
            "bufferViews": [
                { "buffer": 0, "byteOffset": 0, "byteLength": 2 },
                { "buffer": 0, "byteOffset": 4, "byteLength": 24 },
                { "buffer": 0, "byteOffset": 28, "byteLength": 24, "byteStride": 8 },
            ],
            "accessors": [
                { "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0],
                  "sparse": { "count": 2, "indices": { "bufferView": 0, "componentType": 5121 },
                              "values": { "bufferView": 1 } } },
                { "bufferView": 2, "componentType": 5123, "normalized": true, "count": 3, "type": "VEC3",
                  "min": [0,0,0], "max": [1,1,0] },
            ],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }, { "attributes": { "POSITION": 1 } }] }],
        });
        let m = gltf(&doc).unwrap();
        assert_eq!(m.vertices(), &[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 0.], [1., 0., 0.], [0., 1., 0.]]);
    }

    #[test]
    fn external_buffers() {
        let dir = tempfile::tempdir().unwrap();
        let mut bin = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]);
        bin.extend([0u16, 1, 2, 0].iter().flat_map(|i| i.to_le_bytes()));
        std::fs::create_dir(dir.path().join("data")).unwrap();
        std::fs::write(dir.path().join("data/tri angle.bin"), &bin).unwrap();
        let mut doc = triangle_gltf(json!({}));
        doc["buffers"][0]["uri"] = json!("data/tri%20angle.bin");
        let path = dir.path().join("scene.gltf");
        std::fs::write(&path, doc.to_string()).unwrap();
        assert_eq!(crate::io::read_mesh(&path).unwrap().num_faces(), 1);
        // Without a folder, or with a path leaving it, or to a missing file: clean errors.
        assert!(gltf(&doc).unwrap_err().to_string().contains("no folder was given"));
        for (uri, expect) in [
            ("../secret.bin", "outside the glTF file's folder"),
            ("/etc/passwd", "not a relative file path"),
            ("http://example.com/a.bin", "not a relative file path"),
            ("missing.bin", "cannot read"),
        ] {
            doc["buffers"][0]["uri"] = json!(uri);
            std::fs::write(&path, doc.to_string()).unwrap();
            let err = crate::io::read_mesh(&path).unwrap_err().to_string();
            assert!(err.contains(expect), "{uri}: {err}");
        }
    }

    #[test]
    fn glb_round_trip_and_container_errors() {
        let mesh = crate::io::tests::awkward_mesh();
        let mut glb = Vec::new();
        write_glb(&mut glb, &mesh).unwrap();
        assert_eq!(glb.len() % 4, 0);
        assert_eq!(parse_mesh(&glb, Format::Glb, None).unwrap(), mesh);
        // A .gltf that is binary inside is read too.
        assert_eq!(parse_mesh(&glb, Format::Gltf, None).unwrap(), mesh);
        let msg = |b: &[u8]| parse_mesh(b, Format::Glb, None).unwrap_err().to_string();
        assert!(msg(&glb[..40]).contains("truncated"), "{}", msg(&glb[..40]));
        assert!(msg(b"glTF\x02\0\0\0\x04\0\0\0").contains("less than the header"));
        assert!(msg(b"glTF").contains("12-byte GLB header"));
        let mut v1 = glb.clone();
        v1[4] = 1;
        assert!(msg(&v1).contains("GLB version 1"));
        let mut bad_chunk = glb.clone();
        bad_chunk[12..16].copy_from_slice(&100000u32.to_le_bytes());
        assert!(msg(&bad_chunk).contains("declares 100000 bytes"), "{}", msg(&bad_chunk));
        assert!(msg(b"{\"asset\":{\"version\":\"2.0\"}}").contains("GLB signature"));
    }

    #[test]
    fn json_errors() {
        let msg = |d: &serde_json::Value| gltf(d).unwrap_err().to_string();
        assert!(parse_mesh(b"{ not json", Format::Gltf, None).unwrap_err().to_string().contains("invalid JSON"));
        let mut d = triangle_gltf(json!({}));
        d["asset"]["version"] = json!("1.0");
        assert!(msg(&d).contains("version 1.0 is not supported"));
        let mut d = triangle_gltf(json!({}));
        d["accessors"][0]["count"] = json!(100);
        assert!(msg(&d).contains("accessor 0 (POSITION): 100 elements of 12 bytes"), "{}", msg(&d));
        let mut d = triangle_gltf(json!({}));
        d["bufferViews"][0]["byteLength"] = json!(1000);
        assert!(msg(&d).contains("runs past the end of buffer 0"));
        let mut d = triangle_gltf(json!({}));
        d["accessors"][0]["type"] = json!("VEC2");
        assert!(msg(&d).contains("type Vec2, expected Vec3"));
        let mut d = triangle_gltf(json!({}));
        d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(7);
        assert!(msg(&d).contains("POSITION accessor 7 does not exist"));
        let d = triangle_gltf(json!({ "nodes": [{ "mesh": 0, "children": [0] }], "scenes": [{ "nodes": [0] }] }));
        assert!(msg(&d).contains("reached twice"));
        let d = triangle_gltf(json!({ "nodes": [{ "mesh": 3 }] }));
        assert!(msg(&d).contains("mesh 3"));
        let d = triangle_gltf(json!({ "extensionsRequired": ["KHR_draco_mesh_compression"] }));
        assert!(msg(&d).contains("KHR_draco_mesh_compression"));
        let mut d = triangle_gltf(json!({}));
        let bin = f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]);
        let mut bin2 = bin.clone();
        bin2.extend([0u16, 1, 9, 0].iter().flat_map(|i| i.to_le_bytes()));
        d["buffers"][0]["uri"] = json!(b64(&bin2));
        assert!(msg(&d).contains("index 9 refers past the 3 vertices"));
        d["buffers"][0]["byteLength"] = json!(10000);
        assert!(msg(&d).contains("declares 10000 bytes"));
    }
}
