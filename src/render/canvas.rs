//! The RGB canvas the pictures are drawn on: pixels, clipping, lines, rectangles, discs
//! and text in the built-in font.

use super::font::*;

pub(super) type Rgb = [u8; 3];
pub(super) const WHITE: Rgb = [255, 255, 255];
pub(super) const BLACK: Rgb = [0, 0, 0];
pub(super) const GRID: Rgb = [225, 225, 225];
pub(super) const NAN_GREY: Rgb = [150, 150, 150];

/// An RGB image being drawn.
pub(super) struct Canvas {
    pub(super) w: i32,
    pub(super) h: i32,
    pub(super) px: Vec<u8>,
    /// Drawing is restricted to `[x0, x1) × [y0, y1)`.
    pub(super) clip: (i32, i32, i32, i32),
}

impl Canvas {
    pub(super) fn new(w: u32, h: u32) -> Self {
        let (w, h) = (w as i32, h as i32);
        Canvas {
            w,
            h,
            px: vec![255; (w * h * 3) as usize],
            clip: (0, 0, w, h),
        }
    }

    pub(super) fn set_clip(&mut self, x0: i32, y0: i32, x1: i32, y1: i32) {
        self.clip = (x0.max(0), y0.max(0), x1.min(self.w), y1.min(self.h));
    }

    pub(super) fn reset_clip(&mut self) {
        self.clip = (0, 0, self.w, self.h);
    }

    pub(super) fn put(&mut self, x: i32, y: i32, c: Rgb) {
        let (x0, y0, x1, y1) = self.clip;
        if x >= x0 && x < x1 && y >= y0 && y < y1 {
            let i = ((y * self.w + x) * 3) as usize;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    pub(super) fn fill_rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        for y in y0..y1 {
            for x in x0..x1 {
                self.put(x, y, c);
            }
        }
    }

    /// One-pixel outline of the rectangle with corners `(x0, y0)` and `(x1, y1)` inclusive.
    pub(super) fn rect_outline(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        self.fill_rect(x0, y0, x1 + 1, y0 + 1, c);
        self.fill_rect(x0, y1, x1 + 1, y1 + 1, c);
        self.fill_rect(x0, y0, x0 + 1, y1 + 1, c);
        self.fill_rect(x1, y0, x1 + 1, y1 + 1, c);
    }

    /// Filled disk of diameter `d` centred at `(cx, cy)` (pixel centres at `+0.5`).
    pub(super) fn fill_disk(&mut self, cx: f64, cy: f64, d: f64, c: Rgb) {
        let r = 0.5 * d.max(1.0);
        let r2 = r * r;
        let (xa, xb) = ((cx - r).floor() as i32, (cx + r).ceil() as i32);
        let (ya, yb) = ((cy - r).floor() as i32, (cy + r).ceil() as i32);
        let mut any = false;
        for y in ya..=yb {
            for x in xa..=xb {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r2 {
                    self.put(x, y, c);
                    any = true;
                }
            }
        }
        if !any {
            self.put(cx.floor() as i32, cy.floor() as i32, c);
        }
    }

    /// Filled axis-aligned square of side `d` centred at `(cx, cy)`.
    pub(super) fn fill_square(&mut self, cx: f64, cy: f64, d: f64, c: Rgb) {
        let d = d.max(1.0);
        let x0 = (cx - 0.5 * d).round() as i32;
        let y0 = (cy - 0.5 * d).round() as i32;
        let n = d.round().max(1.0) as i32;
        self.fill_rect(x0, y0, x0 + n, y0 + n, c);
    }

    /// Filled triangle (pointing up) or diamond of size `d` centred at `(cx, cy)`.
    pub(super) fn fill_polygon_marker(&mut self, cx: f64, cy: f64, d: f64, diamond: bool, c: Rgb) {
        let r = 0.5 * d;
        let (ya, yb) = ((cy - r).floor() as i32, (cy + r).ceil() as i32);
        let (xa, xb) = ((cx - r).floor() as i32, (cx + r).ceil() as i32);
        for y in ya..=yb {
            for x in xa..=xb {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                let inside = if diamond {
                    dx.abs() + dy.abs() <= r
                } else {
                    // Apex at the top, base at the bottom.
                    dy <= r && dy >= -r && dx.abs() <= 0.5 * (dy + r)
                };
                if inside {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A line of the given width from `(x0, y0)` to `(x1, y1)`.
    pub(super) fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, width: f64, c: Rgb) {
        let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            self.fill_disk(x0 + t * (x1 - x0), y0 + t * (y1 - y0), width, c);
        }
    }

    /// Draws `s` with its top-left corner at `(x, y)`.
    pub(super) fn text(&mut self, x: i32, y: i32, s: &str, scale: i32, c: Rgb) {
        for (k, ch) in s.chars().enumerate() {
            let gx = x + k as i32 * advance(scale);
            for (col, bits) in glyph(ch).iter().enumerate() {
                for row in 0..8 {
                    if bits & (1 << row) != 0 {
                        let px = gx + col as i32 * scale;
                        let py = y + row * scale;
                        self.fill_rect(px, py, px + scale, py + scale, c);
                    }
                }
            }
        }
    }

    /// Draws `s` aligned horizontally and vertically relative to `(x, y)`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn text_aligned(
        &mut self,
        x: i32,
        y: i32,
        s: &str,
        scale: i32,
        c: Rgb,
        h: Align,
        v: Align,
    ) {
        let w = text_width(s, scale);
        let hh = text_height(scale);
        let x0 = match h {
            Align::Start => x,
            Align::Center => x - w / 2,
            Align::End => x - w,
        };
        let y0 = match v {
            Align::Start => y,
            Align::Center => y - hh / 2,
            Align::End => y - hh,
        };
        self.text(x0, y0, s, scale, c);
    }

    /// Draws `s` rotated 90° counter-clockwise (reading bottom to top), centred on `(cx, cy)`.
    pub(super) fn text_vertical(&mut self, cx: i32, cy: i32, s: &str, scale: i32, c: Rgb) {
        let w = text_width(s, scale);
        let x_left = cx - text_height(scale) / 2; // glyph top row maps to the left
        let y_bottom = cy + w / 2;
        for (k, ch) in s.chars().enumerate() {
            let gy = y_bottom - k as i32 * advance(scale);
            for (col, bits) in glyph(ch).iter().enumerate() {
                for row in 0..8 {
                    if bits & (1 << row) != 0 {
                        let px = x_left + row * scale;
                        let py = gy - (col as i32 + 1) * scale;
                        self.fill_rect(px, py, px + scale, py + scale, c);
                    }
                }
            }
        }
    }

    pub(super) fn is_background(&self, x: i32, y: i32) -> bool {
        let i = ((y * self.w + x) * 3) as usize;
        self.px[i..i + 3] == WHITE
    }
}
