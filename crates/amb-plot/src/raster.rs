//! An RGB canvas with a clip rectangle: anti-aliased thick lines, filled
//! rectangles and bitmap text.
//!
//! Coordinates are continuous device pixels: pixel `(i, j)` covers
//! `[i, i + 1) x [j, j + 1)`, `y` grows downwards.

use crate::font::{glyph, CELL_W};
use crate::{Image, Rect};

/// A drawing surface over an [`Image`], clipping everything to `clip`.
pub(crate) struct Canvas {
    pub img: Image,
    clip: Rect,
}

impl Canvas {
    /// A canvas of `width x height` filled with `bg`.
    pub fn new(width: u32, height: u32, bg: [u8; 3]) -> Self {
        let mut rgb = Vec::with_capacity(width as usize * height as usize * 3);
        for _ in 0..width as usize * height as usize {
            rgb.extend_from_slice(&bg);
        }
        Canvas {
            img: Image { width, height, rgb },
            clip: Rect::new(0, 0, width as i32, height as i32),
        }
    }

    /// The whole image as clip rectangle.
    pub fn full(&self) -> Rect {
        Rect::new(0, 0, self.img.width as i32, self.img.height as i32)
    }

    /// Clip further drawing to `r` (intersected with the image).
    pub fn set_clip(&mut self, r: Rect) {
        let f = self.full();
        self.clip = Rect::new(
            r.x0.max(f.x0),
            r.y0.max(f.y0),
            r.x1.min(f.x1).max(r.x0.max(f.x0)),
            r.y1.min(f.y1).max(r.y0.max(f.y0)),
        );
    }

    /// Blend `c` over pixel `(x, y)` with opacity `a` in `[0, 1]`.
    #[inline]
    pub fn blend(&mut self, x: i64, y: i64, c: [u8; 3], a: f64) {
        let r = self.clip;
        if x < r.x0 as i64 || x >= r.x1 as i64 || y < r.y0 as i64 || y >= r.y1 as i64 || a <= 0.0 {
            return;
        }
        let i = (y as usize * self.img.width as usize + x as usize) * 3;
        let p = &mut self.img.rgb[i..i + 3];
        if a >= 0.999 {
            p.copy_from_slice(&c);
        } else {
            for k in 0..3 {
                let v = p[k] as f64 + (c[k] as f64 - p[k] as f64) * a;
                p[k] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Fill the integer rectangle `[x0, x1) x [y0, y1)`.
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3], a: f64) {
        let r = self.clip;
        let (x0, x1) = (x0.max(r.x0 as i64), x1.min(r.x1 as i64));
        let (y0, y1) = (y0.max(r.y0 as i64), y1.min(r.y1 as i64));
        for y in y0..y1 {
            for x in x0..x1 {
                self.blend(x, y, c, a);
            }
        }
    }

    /// An anti-aliased line of width `w` pixels from `(x0, y0)` to
    /// `(x1, y1)`; a zero-length line draws a square dot of side `w`.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, w: f64, c: [u8; 3]) {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let pad = w + 2.0;
        let r = self.clip;
        let Some((x0, y0, x1, y1)) = clip_segment(
            (x0, y0, x1, y1),
            r.x0 as f64 - pad,
            r.y0 as f64 - pad,
            r.x1 as f64 + pad,
            r.y1 as f64 + pad,
        ) else {
            return;
        };
        let (dx, dy) = (x1 - x0, y1 - y0);
        if dx.abs() >= dy.abs() {
            self.line_major(x0, y0, x1, y1, w, c, false);
        } else {
            self.line_major(y0, x0, y1, x1, w, c, true);
        }
    }

    /// Line along its major axis `u` (x unless `swapped`), covering for
    /// each pixel column of `u` the minor-axis span of the stroke.
    #[allow(clippy::too_many_arguments)]
    fn line_major(
        &mut self,
        mut u0: f64,
        mut v0: f64,
        mut u1: f64,
        mut v1: f64,
        w: f64,
        c: [u8; 3],
        swapped: bool,
    ) {
        if u0 > u1 {
            std::mem::swap(&mut u0, &mut u1);
            std::mem::swap(&mut v0, &mut v1);
        }
        let du = u1 - u0;
        let slope = if du > 1e-12 { (v1 - v0) / du } else { 0.0 };
        let half_v = 0.5 * w * (1.0 + slope * slope).sqrt();
        // Extend the stroke by half a width at both ends (square caps) so
        // short segments and dots stay visible.
        let (s0, s1) = (u0 - 0.5 * w, u1 + 0.5 * w);
        let (i0, i1) = (s0.floor() as i64, (s1 - 1e-9).floor() as i64);
        for i in i0..=i1 {
            // Coverage of this column along the major axis.
            let cu = (s1.min(i as f64 + 1.0) - s0.max(i as f64)).clamp(0.0, 1.0);
            if cu <= 0.0 {
                continue;
            }
            let uc = (i as f64 + 0.5).clamp(u0, u1);
            let vc = v0 + slope * (uc - u0);
            let (lo, hi) = (vc - half_v, vc + half_v);
            let (j0, j1) = (lo.floor() as i64, (hi - 1e-9).floor() as i64);
            for j in j0..=j1 {
                let cv = (hi.min(j as f64 + 1.0) - lo.max(j as f64)).clamp(0.0, 1.0);
                let a = cu * cv;
                if swapped {
                    self.blend(j, i, c, a);
                } else {
                    self.blend(i, j, c, a);
                }
            }
        }
    }

    /// Draw `text` with its top-left corner at `(x, y)`, each font pixel a
    /// `scale x scale` square.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: u32, c: [u8; 3]) {
        self.glyph_pixels(text, scale, c, |adv, col, row| (x + adv + col, y + row));
    }

    /// Draw `text` rotated 90 degrees counter-clockwise (reading bottom to
    /// top), the glyph tops facing left, starting at the bottom-left corner
    /// `(x, y)`.
    pub fn text_vertical(&mut self, x: i64, y: i64, text: &str, scale: u32, c: [u8; 3]) {
        let s = scale as i64;
        self.glyph_pixels(text, scale, c, |adv, col, row| (x + row, y - adv - col - s));
    }

    /// Fill the `scale x scale` square of every lit font pixel of `text`;
    /// `at(advance, col, row)` places its top-left corner from the
    /// character's advance along the text and the pixel's column and row
    /// in the glyph (all in pixels).
    fn glyph_pixels(
        &mut self,
        text: &str,
        scale: u32,
        c: [u8; 3],
        at: impl Fn(i64, i64, i64) -> (i64, i64),
    ) {
        let s = scale as i64;
        let mut adv = 0;
        for ch in text.chars() {
            let g = glyph(ch);
            for (col, bits) in g.iter().enumerate() {
                for row in 0..8 {
                    if bits >> row & 1 == 1 {
                        let (px, py) = at(adv, col as i64 * s, row * s);
                        self.fill_rect(px, py, px + s, py + s, c, 1.0);
                    }
                }
            }
            adv += CELL_W as i64 * s;
        }
    }
}

/// Liang-Barsky clipping of a segment to `[xmin, xmax] x [ymin, ymax]`.
fn clip_segment(
    (x0, y0, x1, y1): (f64, f64, f64, f64),
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
) -> Option<(f64, f64, f64, f64)> {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (p, q) in [
        (-dx, x0 - xmin),
        (dx, xmax - x0),
        (-dy, y0 - ymin),
        (dy, ymax - y0),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_keeps_inside_and_cuts_outside() {
        assert_eq!(
            clip_segment((1.0, 1.0, 2.0, 2.0), 0.0, 0.0, 10.0, 10.0),
            Some((1.0, 1.0, 2.0, 2.0))
        );
        let (a, b, c, d) = clip_segment((-10.0, 5.0, 20.0, 5.0), 0.0, 0.0, 10.0, 10.0).unwrap();
        assert_eq!((a, b, c, d), (0.0, 5.0, 10.0, 5.0));
        assert_eq!(
            clip_segment((-10.0, -1.0, 20.0, -1.0), 0.0, 0.0, 10.0, 10.0),
            None
        );
    }

    #[test]
    fn line_respects_clip_rectangle() {
        let mut cv = Canvas::new(20, 20, [255; 3]);
        cv.set_clip(Rect::new(5, 5, 15, 15));
        cv.line(-100.0, 10.0, 100.0, 10.0, 2.0, [0, 0, 0]);
        for y in 0..20 {
            for x in 0..20 {
                let lit = cv.img.pixel(x, y) != [255; 3];
                let inside = (5..15).contains(&x) && (5..15).contains(&y);
                assert!(!lit || inside, "pixel ({x}, {y}) drawn outside clip");
            }
        }
        assert_eq!(cv.img.pixel(10, 9), [0, 0, 0]);
        assert_eq!(cv.img.pixel(10, 10), [0, 0, 0]);
    }
}
