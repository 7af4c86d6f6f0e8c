//! TEMPORARY plain attention (replaced by the fused module).
use candle_core::{Result, Tensor, D};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub faces: usize,
    pub q_per_face: usize,
    pub k_per_face: usize,
}

pub struct AttnSpec<'a> {
    pub key_mask: Option<&'a Tensor>,
    pub window: Option<Window>,
    pub scale: f64,
}

pub fn attention(q: &Tensor, k: &Tensor, v: &Tensor, spec: &AttnSpec) -> Result<Tensor> {
    let (b, _h, sq, _d) = q.dims4()?;
    let sk = k.dim(2)?;
    let mut s = (q.matmul(&k.t()?)? * spec.scale)?;
    let mut allow: Option<Tensor> = None;
    if let Some(w) = spec.window {
        let mut m = vec![0u8; sq * sk];
        for i in 0..sq {
            let f = i / w.q_per_face;
            let lo = f.saturating_sub(w.faces) * w.k_per_face;
            let hi = ((f + w.faces + 1) * w.k_per_face).min(sk);
            for j in lo..hi {
                m[i * sk + j] = 1;
            }
        }
        allow = Some(Tensor::from_vec(m, (1, 1, sq, sk), q.device())?);
    }
    if let Some(km) = spec.key_mask {
        let km = km.reshape((b, 1, 1, sk))?;
        allow = Some(match allow {
            Some(a) => a.broadcast_mul(&km)?,
            None => km,
        });
    }
    if let Some(a) = &allow {
        let a = a.broadcast_as(s.shape())?;
        let neg = Tensor::full(f32::NEG_INFINITY, s.shape(), s.device())?;
        s = a.where_cond(&s, &neg)?;
    }
    let mx = s.max_keepdim(D::Minus1)?;
    let mx = mx.maximum(&Tensor::full(-1e30f32, mx.shape(), mx.device())?)?;
    let e = s.broadcast_sub(&mx)?.exp()?;
    let den = (e.sum_keepdim(D::Minus1)? + 1e-30)?;
    e.broadcast_div(&den)?.matmul(v)
}
