//! Line charts with a log-scale y axis (training curves): one polyline per series, decade grid lines
//! with labels, a legend.

use super::font::{draw_text, text_height, text_width};
use super::Image;

/// One curve: `(x, y)` points in x order; points with y ≤ 0 or non-finite are skipped (log axis).
#[derive(Clone, Debug)]
pub struct Series {
    /// The legend label.
    pub name: String,
    /// The sRGB line colour.
    pub colour: [u8; 3],
    /// The `(x, y)` points.
    pub points: Vec<(f64, f64)>,
}

const BG: [u8; 3] = [255, 255, 255];
const AXIS: [u8; 3] = [60, 60, 60];
const GRID: [u8; 3] = [225, 225, 225];

fn line(img: &mut Image, (x0, y0): (f64, f64), (x1, y1): (f64, f64), colour: [u8; 3]) {
    let n = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
    for i in 0..=n {
        let f = i as f64 / n as f64;
        let (x, y) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
        img.fill_rect(x.round() as i64, y.round() as i64, 2, 2, colour);
    }
}

/// A tick label: thousands as `k` with as many decimals as the value needs (up to two), so that
/// neighbouring ticks such as 1,500 and 2,250 do not both read "2k".
fn fmt_tick(v: f64) -> String {
    if v >= 1000.0 {
        let k = format!("{:.2}", v / 1000.0);
        format!("{}k", k.trim_end_matches('0').trim_end_matches('.'))
    } else if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// A `width × height` chart of `series` titled `title`, x labelled `x_label`, y on a log scale.
pub fn line_chart(series: &[Series], title: &str, x_label: &str, width: u32, height: u32) -> Image {
    let mut img = Image::new(width, height, BG);
    let scale = 1;
    let th = text_height(scale) as i64;
    let (left, right, top, bottom) = (54i64, 12i64, 10 + th + 6, 2 * th + 14);
    let (pw, ph) = ((width as i64 - left - right).max(10), (height as i64 - top - bottom).max(10));
    let pts =
        || series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite() && *y > 0.0);
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts() {
        x_lo = x_lo.min(x);
        x_hi = x_hi.max(x);
        y_lo = y_lo.min(y);
        y_hi = y_hi.max(y);
    }
    draw_text(&mut img, left, 6, scale, AXIS, title);
    if !x_lo.is_finite() {
        draw_text(&mut img, left, top + ph / 2, scale, AXIS, "no data yet");
        return img;
    }
    if x_hi <= x_lo {
        x_hi = x_lo + 1.0;
    }
    let (ly_lo, mut ly_hi) = (y_lo.log10().floor(), y_hi.log10().ceil());
    if ly_hi <= ly_lo {
        ly_hi = ly_lo + 1.0;
    }
    let px = |x: f64| left as f64 + (x - x_lo) / (x_hi - x_lo) * pw as f64;
    let py = |y: f64| top as f64 + (ly_hi - y.log10()) / (ly_hi - ly_lo) * ph as f64;
    // Grid: 1, 2, 5 × 10^k.
    let mut e = ly_lo;
    while e <= ly_hi {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powf(e);
            if v.log10() > ly_hi + 1e-9 {
                break;
            }
            let y = py(v).round() as i64;
            img.fill_rect(left, y, pw as u32, 1, GRID);
            let label = fmt_tick(v);
            draw_text(&mut img, left - 6 - text_width(&label, scale) as i64, y - th / 2, scale, AXIS, &label);
        }
        e += 1.0;
    }
    for k in 0..=4 {
        let x = x_lo + (x_hi - x_lo) * k as f64 / 4.0;
        let label = fmt_tick(x.round());
        let xp = px(x).round() as i64;
        img.fill_rect(xp, top + ph, 1, 4, AXIS);
        draw_text(&mut img, xp - text_width(&label, scale) as i64 / 2, top + ph + 6, scale, AXIS, &label);
    }
    img.fill_rect(left, top, 1, ph as u32, AXIS);
    img.fill_rect(left, top + ph, pw as u32, 1, AXIS);
    draw_text(&mut img, left + pw / 2 - text_width(x_label, scale) as i64 / 2, top + ph + th + 8, scale, AXIS, x_label);
    // The legend follows the title on its line, never over it.
    let mut legend_x = left + text_width(title, scale) as i64 + 24;
    for s in series {
        let mut prev: Option<(f64, f64)> = None;
        for &(x, y) in s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite() && *y > 0.0) {
            let p = (px(x), py(y));
            if let Some(q) = prev {
                line(&mut img, q, p, s.colour);
            }
            prev = Some(p);
        }
        img.fill_rect(legend_x, 6 + th / 2 - 1, 10, 3, s.colour);
        draw_text(&mut img, legend_x + 13, 6, scale, s.colour, &s.name);
        legend_x += 13 + text_width(&s.name, scale) as i64 + 12;
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_keep_neighbouring_thousands_apart() {
        let labels: Vec<String> = [1.0, 751.0, 1500.0, 2250.0, 3000.0, 12000.0, 0.5].map(fmt_tick).into();
        assert_eq!(labels, ["1", "751", "1.5k", "2.25k", "3k", "12k", "0.5"]);
    }

    #[test]
    fn a_falling_curve_is_drawn_from_top_left_to_bottom_right() {
        let s = Series {
            name: "loss".into(),
            colour: [200, 0, 0],
            points: (1..100).map(|i| (i as f64, 10.0 / i as f64)).collect(),
        };
        let img = line_chart(&[s], "training losses (EMA 0.05)", "step", 400, 240);
        let red =
            |x0: u32, x1: u32, y0: u32, y1: u32| (x0..x1).any(|x| (y0..y1).any(|y| img.pixel(x, y) == [200, 0, 0]));
        assert!(red(54, 120, 20, 120), "the start is high on the left");
        assert!(red(300, 390, 120, 220), "the end is low on the right");
        // The legend's first swatch starts after the title's last column of ink.
        let title_end = (0..400u32).rev().find(|&x| (0..20).any(|y| img.pixel(x, y) == AXIS)).unwrap();
        let swatch = (0..400u32).find(|&x| (0..20).any(|y| img.pixel(x, y) == [200, 0, 0])).unwrap();
        assert!(swatch > title_end, "legend at {swatch} overlaps the title ending at {title_end}");
        let empty = line_chart(&[], "t", "step", 200, 100);
        assert_eq!(empty.width(), 200);
    }
}
