//! Self-contained PNG figures: a coloured cross-section scatter plot with a colour bar, and a
//! line plot (e.g. speed-up or efficiency against threads).
//!
//! Everything is drawn by a tiny rasteriser into an RGB buffer, with a built-in 5×7 bitmap
//! font (printable ASCII plus `µ`, `°`), and encoded as PNG with `flate2`. No system fonts and
//! no external programs are needed. Characters outside the font are drawn as `?`.

use super::canvas::*;
use super::font::*;
use super::png::*;
use crate::io::OutputError;
use std::path::Path;

/// Pixel size `(width, height)` of [`render_scatter_png`] images.
pub const SCATTER_SIZE: (u32, u32) = (1000, 800);
/// Pixel size `(width, height)` of [`render_lines_png`] images.
pub const LINES_SIZE: (u32, u32) = (900, 650);

/// Series colours of [`render_lines_png`] (matplotlib's "tab10").
const PALETTE: [Rgb; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// "Nice" tick values (steps of 1, 2, 2.5 or 5 × 10^k) covering `[lo, hi]`, about `target` of
/// them, and the step.
fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let target = target.max(1);
    let raw = span / target as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let count = |step: f64| ((hi / step + 1e-9).floor() - (lo / step - 1e-9).ceil()) as usize + 1;
    let step = [1.0, 2.0, 2.5, 5.0, 10.0, 20.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| count(s) <= target + 1)
        .unwrap_or(20.0 * mag);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    (ticks, step)
}

/// Labels for `ticks` (spaced by `step`) with as many decimals as the step needs; scientific
/// notation with a common exponent for very large or small magnitudes.
fn tick_labels(ticks: &[f64], step: f64) -> Vec<String> {
    let amax = ticks.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    let decimals = |s: f64| -> usize {
        let d = -(s.log10() + 1e-9).floor();
        let mut d = d.max(0.0) as usize;
        // 2.5 × 10^k needs one more digit than 10^k.
        if ((s / 10f64.powi(-(d as i32))) - (s / 10f64.powi(-(d as i32))).round()).abs() > 1e-6 {
            d += 1;
        }
        d.min(12)
    };
    let clean = |s: String| -> String {
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    };
    if amax != 0.0 && !(1e-2..1e5).contains(&amax) {
        let exp = amax.log10().floor() as i32;
        let scale = 10f64.powi(exp);
        let d = decimals(step / scale);
        ticks
            .iter()
            .map(|t| {
                let m = clean(format!("{:.*}", d, t / scale));
                if m == "0" || m.chars().all(|c| c == '0' || c == '.') {
                    "0".to_string()
                } else {
                    format!("{m}e{exp}")
                }
            })
            .collect()
    } else {
        let d = decimals(step);
        ticks
            .iter()
            .map(|t| clean(format!("{:.*}", d, t)))
            .collect()
    }
}

/// The "jet" colour map: blue → cyan → yellow → red for `t` in `[0, 1]`.
fn jet(t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    let ch = |x: f64| ((1.5 - x.abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [ch(4.0 * t - 3.0), ch(4.0 * t - 2.0), ch(4.0 * t - 1.0)]
}

/// Finite min and max of `v`, if any.
fn finite_range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    v.filter(|x| x.is_finite()).fold(None, |acc, x| match acc {
        None => Some((x, x)),
        Some((a, b)) => Some((a.min(x), b.max(x))),
    })
}

/// Widens a degenerate range so that `hi > lo`.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    if hi > lo {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 0.5 } else { 0.05 * lo.abs() };
        (lo - d, hi + d)
    }
}

/// Largest text scale (≤ `max_scale`, ≥ 1) at which `s` fits in `width` pixels.
fn fit_scale(s: &str, width: i32, max_scale: i32) -> i32 {
    (1..=max_scale)
        .rev()
        .find(|&k| text_width(s, k) <= width)
        .unwrap_or(1)
}

// ---------------------------------------------------------------------------------------------
// Scatter plot

/// A cross-section picture: a coloured marker per point `(xs[i], ys[i])`, coloured by
/// `values[i]` with the jet colour map clamped to `[vmin, vmax]`, in an equal-aspect axis box
/// with ticks, a vertical colour bar labelled `colorbar_label`, and `title` on top (e.g.
/// `"t = 20.0 µs"`). The image is [`SCATTER_SIZE`] pixels.
///
/// `marker_px` is the marker diameter in pixels (disks from 3 px up, squares below); `0` or
/// less picks one from the mean point spacing. Non-finite values are drawn grey, points with
/// non-finite coordinates are skipped. When `vmin`/`vmax` are not finite or `vmin >= vmax`,
/// the finite data range is used.
#[derive(Clone, Copy, Debug)]
pub struct Scatter<'a> {
    /// Horizontal coordinates.
    pub xs: &'a [f64],
    /// Vertical coordinates.
    pub ys: &'a [f64],
    /// The value of each point.
    pub values: &'a [f64],
    /// The title on top.
    pub title: &'a str,
    /// The colour bar's label.
    pub colorbar_label: &'a str,
    /// Lower end of the colour map.
    pub vmin: f64,
    /// Upper end of the colour map.
    pub vmax: f64,
    /// Marker diameter in pixels (0: from the point spacing).
    pub marker_px: f64,
}

/// Draws `plot` ([`Scatter`]) as a PNG file, written atomically.
pub fn render_scatter_png(path: &Path, plot: &Scatter) -> Result<(), OutputError> {
    let cv = scatter_canvas(plot).map_err(|m| OutputError::format("write", path, m))?;
    save(path, &cv)
}

/// The picture of [`render_scatter_png`] as `(width, height, RGB bytes row by row)`, for
/// callers that encode it themselves (e.g. as a GIF frame).
pub fn render_scatter_rgb(plot: &Scatter) -> Result<(u32, u32, Vec<u8>), String> {
    let cv = scatter_canvas(plot)?;
    Ok((cv.w as u32, cv.h as u32, cv.px))
}

fn scatter_canvas(plot: &Scatter) -> Result<Canvas, String> {
    let Scatter {
        xs,
        ys,
        values,
        title,
        colorbar_label,
        vmin,
        vmax,
        marker_px,
    } = *plot;
    if xs.len() != ys.len() || xs.len() != values.len() {
        return Err(format!(
            "scatter plot needs equally long inputs, got {} x, {} y, {} values",
            xs.len(),
            ys.len(),
            values.len()
        ));
    }
    let (w, h) = SCATTER_SIZE;
    let mut cv = Canvas::new(w, h);
    let (w, h) = (w as i32, h as i32);

    // Title.
    let title_scale = fit_scale(title, w - 40, 3);
    cv.text_aligned(
        w / 2,
        22,
        title,
        title_scale,
        BLACK,
        Align::Center,
        Align::Start,
    );

    // Data extent, padded by 3 % on each side.
    let pts = || {
        xs.iter()
            .zip(ys)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (x_lo, x_hi) = finite_range(pts().map(|(x, _)| *x)).unwrap_or((0.0, 1.0));
    let (y_lo, y_hi) = finite_range(pts().map(|(_, y)| *y)).unwrap_or((0.0, 1.0));
    let (mut dx, mut dy) = (x_hi - x_lo, y_hi - y_lo);
    if dx <= 0.0 && dy <= 0.0 {
        (dx, dy) = (1.0, 1.0);
    } else if dx <= 0.0 {
        dx = dy;
    } else if dy <= 0.0 {
        dy = dx;
    }
    let pad = 0.03 * dx.max(dy);
    let (x0, x1) = (
        0.5 * (x_lo + x_hi) - 0.5 * dx - pad,
        0.5 * (x_lo + x_hi) + 0.5 * dx + pad,
    );
    let (y0, y1) = (
        0.5 * (y_lo + y_hi) - 0.5 * dy - pad,
        0.5 * (y_lo + y_hi) + 0.5 * dy + pad,
    );

    // Axis box: equal aspect inside the available area.
    let (area_l, area_r, area_t, area_b) = (150, w - 230, 80, h - 80);
    let (aw, ah) = ((area_r - area_l) as f64, (area_b - area_t) as f64);
    let s = (aw / (x1 - x0)).min(ah / (y1 - y0));
    let (bw, bh) = ((x1 - x0) * s, (y1 - y0) * s);
    let bl = area_l as f64 + 0.5 * (aw - bw);
    let bt = area_t as f64 + 0.5 * (ah - bh);
    let (box_l, box_t) = (bl.round() as i32, bt.round() as i32);
    let (box_r, box_b) = ((bl + bw).round() as i32, (bt + bh).round() as i32);
    let to_px = |x: f64, y: f64| (bl + (x - x0) * s, bt + (y1 - y) * s);

    // Colour range.
    let (vlo, vhi) = if vmin.is_finite() && vmax.is_finite() && vmin < vmax {
        (vmin, vmax)
    } else {
        let (a, b) = finite_range(values.iter().copied()).unwrap_or((0.0, 1.0));
        widen(a, b)
    };

    // Markers.
    let n = pts().count();
    let marker = if marker_px > 0.0 && marker_px.is_finite() {
        marker_px
    } else {
        let spacing = ((x_hi - x_lo).max(0.0) * (y_hi - y_lo).max(0.0) / n.max(1) as f64).sqrt();
        let spacing = if spacing > 0.0 {
            spacing
        } else {
            0.01 * dx.max(dy)
        };
        (spacing * s).clamp(1.0, 30.0)
    };
    cv.set_clip(box_l + 1, box_t + 1, box_r, box_b);
    for ((x, y), v) in xs.iter().zip(ys).zip(values) {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let c = if v.is_finite() {
            jet((v - vlo) / (vhi - vlo))
        } else {
            NAN_GREY
        };
        let (px, py) = to_px(*x, *y);
        if marker >= 3.0 {
            cv.fill_disk(px, py, marker, c);
        } else {
            cv.fill_square(px, py, marker, c);
        }
    }
    cv.reset_clip();
    cv.rect_outline(box_l, box_t, box_r, box_b, BLACK);

    // Axis ticks and labels.
    let tick_scale = 2;
    let (xt, xstep) = nice_ticks(x0, x1, ((bw / 110.0).round() as usize).clamp(2, 8));
    let (yt, ystep) = nice_ticks(y0, y1, ((bh / 80.0).round() as usize).clamp(2, 8));
    let ylabels = tick_labels(&yt, ystep);
    let ylabel_w = ylabels
        .iter()
        .map(|l| text_width(l, tick_scale))
        .max()
        .unwrap_or(0);
    let ticks = (&xt[..], &tick_labels(&xt, xstep)[..], &yt[..], &ylabels[..]);
    let plot_box = (box_l, box_t, box_r, box_b);
    axis_ticks(
        &mut cv,
        plot_box,
        &to_px,
        (x0, y0),
        ticks,
        tick_scale,
        false,
    );
    cv.text_aligned(
        (box_l + box_r) / 2,
        box_b + 40,
        "x",
        2,
        BLACK,
        Align::Center,
        Align::Start,
    );
    let y_mid = (box_t + box_b) / 2;
    cv.text_aligned(
        box_l - 28 - ylabel_w,
        y_mid,
        "y",
        2,
        BLACK,
        Align::End,
        Align::Center,
    );

    // Colour bar.
    let bar_h = (box_b - box_t).max(300).min(area_b - area_t);
    let bar_t = (box_t + box_b) / 2 - bar_h / 2;
    let bar_b = bar_t + bar_h;
    let bar_l = box_r + 40;
    let bar_r = bar_l + 28;
    for y in bar_t..=bar_b {
        let c = jet((bar_b - y) as f64 / bar_h as f64);
        cv.fill_rect(bar_l, y, bar_r, y + 1, c);
    }
    cv.rect_outline(bar_l, bar_t, bar_r, bar_b, BLACK);
    let (ct, cstep) = nice_ticks(vlo, vhi, 6);
    let clabels = tick_labels(&ct, cstep);
    let clabel_w = clabels
        .iter()
        .map(|l| text_width(l, tick_scale))
        .max()
        .unwrap_or(0);
    for (t, label) in ct.iter().zip(&clabels) {
        let py = (bar_b as f64 - (t - vlo) / (vhi - vlo) * bar_h as f64).round() as i32;
        cv.fill_rect(bar_r, py, bar_r + 6, py + 1, BLACK);
        cv.text_aligned(
            bar_r + 10,
            py,
            label,
            tick_scale,
            BLACK,
            Align::Start,
            Align::Center,
        );
    }
    if !colorbar_label.is_empty() {
        let label_scale = fit_scale(colorbar_label, bar_h, 2);
        let lx = (bar_r + 10 + clabel_w + 12 + text_height(label_scale) / 2).min(w - 12);
        cv.text_vertical(lx, (bar_t + bar_b) / 2, colorbar_label, label_scale, BLACK);
    }

    Ok(cv)
}

// ---------------------------------------------------------------------------------------------
// Line plot

/// Draws a line plot: each series as a coloured polyline with markers (circle, square,
/// triangle, diamond, …), axes with ticks and a light grid, axis labels, a legend placed in
/// the emptiest corner, and `title` on top. The image is [`LINES_SIZE`] pixels. Non-finite
/// points are skipped. Written atomically.
pub fn render_lines_png(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> Result<(), OutputError> {
    let (w, h) = LINES_SIZE;
    let mut cv = Canvas::new(w, h);
    let (w, h) = (w as i32, h as i32);
    let tick_scale = 2;

    let title_scale = fit_scale(title, w - 40, 3);
    cv.text_aligned(
        w / 2,
        20,
        title,
        title_scale,
        BLACK,
        Align::Center,
        Align::Start,
    );

    let all = || {
        series
            .iter()
            .flat_map(|(_, p)| p.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (xa, xb) = widen_opt(finite_range(all().map(|p| p.0)));
    let (ya, yb) = widen_opt(finite_range(all().map(|p| p.1)));
    // Axis ranges: the data plus 4 % on each side, so that no marker sits on the frame.
    let (px, py) = (0.04 * (xb - xa), 0.04 * (yb - ya));
    let (x0, x1) = (xa - px, xb + px);
    let (y0, y1) = (ya - py, yb + py);
    let (xt, xstep) = nice_ticks(x0, x1, 8);
    let (yt, ystep) = nice_ticks(y0, y1, 6);
    let ylabels = tick_labels(&yt, ystep);
    let ylabel_w = ylabels
        .iter()
        .map(|l| text_width(l, tick_scale))
        .max()
        .unwrap_or(0);

    let box_l = (ylabel_w + 60).max(90);
    let (box_r, box_t, box_b) = (w - 30, 70, h - 80);
    let to_px = |x: f64, y: f64| {
        (
            box_l as f64 + (x - x0) / (x1 - x0) * (box_r - box_l) as f64,
            box_b as f64 - (y - y0) / (y1 - y0) * (box_b - box_t) as f64,
        )
    };

    // Grid, ticks, labels.
    let ticks = (&xt[..], &tick_labels(&xt, xstep)[..], &yt[..], &ylabels[..]);
    let plot_box = (box_l, box_t, box_r, box_b);
    axis_ticks(&mut cv, plot_box, &to_px, (x0, y0), ticks, tick_scale, true);
    cv.rect_outline(box_l, box_t, box_r, box_b, BLACK);
    let xl_scale = fit_scale(xlabel, box_r - box_l, 2);
    cv.text_aligned(
        (box_l + box_r) / 2,
        box_b + 42,
        xlabel,
        xl_scale,
        BLACK,
        Align::Center,
        Align::Start,
    );
    let yl_scale = fit_scale(ylabel, box_b - box_t, 2);
    cv.text_vertical(
        box_l - 24 - ylabel_w,
        (box_t + box_b) / 2,
        ylabel,
        yl_scale,
        BLACK,
    );

    // Series.
    cv.set_clip(box_l + 1, box_t + 1, box_r, box_b);
    for (k, (_, pts)) in series.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        let px: Vec<(f64, f64)> = pts
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| to_px(x, y))
            .collect();
        for seg in px.windows(2) {
            cv.line(seg[0].0, seg[0].1, seg[1].0, seg[1].1, 2.5, c);
        }
        for &(x, y) in &px {
            draw_marker(&mut cv, k, x, y, 11.0, c);
        }
    }
    cv.reset_clip();

    // Legend in the corner with the fewest data pixels under it.
    let named: Vec<(usize, &str)> = series
        .iter()
        .enumerate()
        .filter(|(_, (name, _))| !name.is_empty())
        .map(|(k, (name, _))| (k, *name))
        .collect();
    if !named.is_empty() {
        let row_h = 26;
        let lw = 60
            + named
                .iter()
                .map(|(_, n)| text_width(n, 2))
                .max()
                .unwrap_or(0)
            + 12;
        let lh = named.len() as i32 * row_h + 12;
        let corners = [
            (box_l + 12, box_t + 12),
            (box_r - 12 - lw, box_t + 12),
            (box_l + 12, box_b - 12 - lh),
            (box_r - 12 - lw, box_b - 12 - lh),
        ];
        let busy = |(lx, ly): (i32, i32)| -> usize {
            let mut n = 0;
            for y in ly.max(0)..(ly + lh).min(h) {
                for x in lx.max(0)..(lx + lw).min(w) {
                    if !cv.is_background(x, y) && cv.px[((y * w + x) * 3) as usize..][..3] != GRID {
                        n += 1;
                    }
                }
            }
            n
        };
        let (lx, ly) = corners
            .iter()
            .copied()
            .min_by_key(|&c| busy(c))
            .unwrap_or(corners[0]);
        cv.fill_rect(lx, ly, lx + lw, ly + lh, WHITE);
        cv.rect_outline(lx, ly, lx + lw, ly + lh, [120, 120, 120]);
        for (row, (k, name)) in named.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let cy = ly + 6 + row as i32 * row_h + row_h / 2;
            cv.line(
                (lx + 10) as f64,
                cy as f64,
                (lx + 50) as f64,
                cy as f64,
                2.5,
                c,
            );
            draw_marker(&mut cv, *k, (lx + 30) as f64, cy as f64, 11.0, c);
            cv.text_aligned(lx + 60, cy, name, 2, BLACK, Align::Start, Align::Center);
        }
    }

    save(path, &cv)
}

/// The tick marks and labels of a plot box (left, top, right, bottom) with the data-to-pixel
/// map `to_px`: the `x` ticks (data values, labels) along the bottom edge at height `y0`,
/// the `y` ticks along the left edge at `x0`; with `grid`, a light line across the box at
/// every tick, drawn first.
fn axis_ticks(
    cv: &mut Canvas,
    (box_l, box_t, box_r, box_b): (i32, i32, i32, i32),
    to_px: &dyn Fn(f64, f64) -> (f64, f64),
    (x0, y0): (f64, f64),
    (xt, xlabels, yt, ylabels): (&[f64], &[String], &[f64], &[String]),
    scale: i32,
    grid: bool,
) {
    for (t, label) in xt.iter().zip(xlabels) {
        let px = to_px(*t, y0).0.round() as i32;
        if grid {
            cv.fill_rect(px, box_t + 1, px + 1, box_b, GRID);
        }
        cv.fill_rect(px, box_b, px + 1, box_b + 7, BLACK);
        cv.text_aligned(
            px,
            box_b + 12,
            label,
            scale,
            BLACK,
            Align::Center,
            Align::Start,
        );
    }
    for (t, label) in yt.iter().zip(ylabels) {
        let py = to_px(x0, *t).1.round() as i32;
        if grid {
            cv.fill_rect(box_l + 1, py, box_r, py + 1, GRID);
        }
        cv.fill_rect(box_l - 6, py, box_l, py + 1, BLACK);
        cv.text_aligned(
            box_l - 10,
            py,
            label,
            scale,
            BLACK,
            Align::End,
            Align::Center,
        );
    }
}

fn widen_opt(r: Option<(f64, f64)>) -> (f64, f64) {
    let (a, b) = r.unwrap_or((0.0, 1.0));
    widen(a, b)
}

/// Marker shape `k % 4`: circle, square, triangle, diamond.
fn draw_marker(cv: &mut Canvas, k: usize, x: f64, y: f64, d: f64, c: Rgb) {
    match k % 4 {
        0 => cv.fill_disk(x, y, d, c),
        1 => cv.fill_square(x, y, d - 1.0, c),
        2 => cv.fill_polygon_marker(x, y, d + 1.0, false, c),
        _ => cv.fill_polygon_marker(x, y, d + 2.0, true, c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::TempDir;
    use std::io::Read;

    /// Minimal PNG reader for what `encode_png` writes: returns `(width, height, rgb)`,
    /// checking the signature, chunk CRCs, format and filter bytes.
    fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let mut pos = 8;
        let (mut w, mut h) = (0, 0);
        let mut idat = Vec::new();
        let mut seen_end = false;
        while pos < bytes.len() {
            let len = u32::from_be_bytes(bytes[pos..pos + 4].try_into().unwrap()) as usize;
            let kind = &bytes[pos + 4..pos + 8];
            let data = &bytes[pos + 8..pos + 8 + len];
            let crc = u32::from_be_bytes(bytes[pos + 8 + len..pos + 12 + len].try_into().unwrap());
            assert_eq!(crc, crc32(&[kind, data]), "bad CRC");
            match kind {
                b"IHDR" => {
                    w = u32::from_be_bytes(data[0..4].try_into().unwrap());
                    h = u32::from_be_bytes(data[4..8].try_into().unwrap());
                    assert_eq!(&data[8..13], &[8, 2, 0, 0, 0]);
                }
                b"IDAT" => idat.extend_from_slice(data),
                b"IEND" => seen_end = true,
                _ => {}
            }
            pos += 12 + len;
        }
        assert!(seen_end);
        let mut raw = Vec::new();
        flate2::read::ZlibDecoder::new(&idat[..])
            .read_to_end(&mut raw)
            .unwrap();
        let stride = w as usize * 3;
        assert_eq!(raw.len(), h as usize * (stride + 1));
        let mut rgb = Vec::with_capacity(h as usize * stride);
        for row in raw.chunks_exact(stride + 1) {
            assert_eq!(row[0], 0);
            rgb.extend_from_slice(&row[1..]);
        }
        (w, h, rgb)
    }

    fn count_pixels(rgb: &[u8], pred: impl Fn(&[u8]) -> bool) -> usize {
        rgb.chunks_exact(3).filter(|p| pred(p)).count()
    }

    #[test]
    fn crc32_matches_reference() {
        assert_eq!(crc32(&[b"123456789"]), 0xcbf4_3926);
        assert_eq!(crc32(&[b"IEND"]), 0xae42_6082);
    }

    #[test]
    fn scatter_png_has_size_and_content() {
        let dir = TempDir::new("scatter");
        let (mut xs, mut ys, mut vs) = (vec![], vec![], vec![]);
        for i in 0..60 {
            for j in 0..20 {
                let (x, y) = (i as f64 * 1e-3, j as f64 * 1e-3);
                xs.push(x);
                ys.push(y);
                vs.push(((x - 0.03).powi(2) + (y - 0.01).powi(2)).sqrt() * 1e8);
            }
        }
        let path = dir.0.join("cut.png");
        let plot = Scatter {
            xs: &xs,
            ys: &ys,
            values: &vs,
            title: "Pressure, t = 20.0 µs",
            colorbar_label: "pressure (Pa)",
            vmin: 0.0,
            vmax: 3.0e6,
            marker_px: 0.0,
        };
        render_scatter_png(&path, &plot).unwrap();
        let (w, h, rgb) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!((w, h), SCATTER_SIZE);
        let non_bg = count_pixels(&rgb, |p| p != WHITE);
        assert!(non_bg > 50_000, "{non_bg}");
        // Both ends of the colour map appear (blue near the centre, red far away).
        let blue = count_pixels(&rgb, |p| p[2] > 200 && p[0] < 60 && p[1] < 60);
        let red = count_pixels(&rgb, |p| p[0] > 200 && p[1] < 60 && p[2] < 60);
        assert!(blue > 500 && red > 500, "blue {blue}, red {red}");
        // Only the final file is left.
        assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 1);
    }

    #[test]
    fn scatter_png_tolerates_degenerate_input() {
        let dir = TempDir::new("scatter-degenerate");
        let path = dir.0.join("one.png");
        let one = Scatter {
            xs: &[1.0],
            ys: &[2.0],
            values: &[f64::NAN],
            title: "t = 0",
            colorbar_label: "",
            vmin: 1.0,
            vmax: 1.0,
            marker_px: 5.0,
        };
        render_scatter_png(&path, &one).unwrap();
        let (w, h, _) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!((w, h), SCATTER_SIZE);
        let empty = dir.0.join("empty.png");
        let none = Scatter {
            xs: &[],
            ys: &[],
            values: &[],
            ..one
        };
        render_scatter_png(&empty, &none).unwrap();
        let bad = dir.0.join("bad.png");
        let unequal = Scatter { ys: &[], ..one };
        let msg = render_scatter_png(&bad, &unequal).unwrap_err().to_string();
        assert!(msg.contains("bad.png"), "{msg}");
        assert!(!bad.exists());
    }

    #[test]
    fn lines_png_has_size_and_content() {
        let dir = TempDir::new("lines");
        let threads = [1.0, 2.0, 4.0, 8.0, 16.0];
        let speedup: Vec<(f64, f64)> = threads
            .iter()
            .map(|&t| (t, t / (1.0 + 0.05 * (t - 1.0))))
            .collect();
        let ideal: Vec<(f64, f64)> = threads.iter().map(|&t| (t, t)).collect();
        let eff: Vec<(f64, f64)> = speedup.iter().map(|&(t, s)| (t, s / t)).collect();
        let path = dir.0.join("speedup.png");
        render_lines_png(
            &path,
            "Strong scaling, 1.2e6 particles",
            "threads",
            "speed-up",
            &[("measured", speedup), ("ideal", ideal), ("efficiency", eff)],
        )
        .unwrap();
        let (w, h, rgb) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!((w, h), LINES_SIZE);
        for c in &PALETTE[..3] {
            let n = count_pixels(&rgb, |p| p == c);
            assert!(n > 300, "colour {c:?}: {n}");
        }
        let dark = count_pixels(&rgb, |p| p == BLACK);
        assert!(dark > 2_000, "{dark}");
    }

    #[test]
    fn lines_png_tolerates_empty_series() {
        let dir = TempDir::new("lines-empty");
        let path = dir.0.join("empty.png");
        render_lines_png(&path, "", "", "", &[]).unwrap();
        render_lines_png(&path, "one", "x", "y", &[("p", vec![(1.0, 1.0)])]).unwrap();
        let (w, h, _) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!((w, h), LINES_SIZE);
    }

    #[test]
    fn tick_labels_are_readable() {
        let (t, s) = nice_ticks(0.0, 1.0, 5);
        assert_eq!(
            tick_labels(&t, s),
            ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        let (t, s) = nice_ticks(0.0, 16.0, 8);
        assert_eq!(
            tick_labels(&t, s),
            ["0", "2", "4", "6", "8", "10", "12", "14", "16"]
        );
        let (t, s) = nice_ticks(0.0, 3.0e6, 6);
        assert_eq!(
            tick_labels(&t, s),
            ["0", "0.5e6", "1.0e6", "1.5e6", "2.0e6", "2.5e6", "3.0e6"]
        );
        let (t, s) = nice_ticks(0.0, 1.0e-3, 4);
        assert_eq!(
            tick_labels(&t, s),
            ["0", "0.25e-3", "0.50e-3", "0.75e-3", "1.00e-3"]
        );
        let (t, s) = nice_ticks(-0.025, 0.025, 5);
        assert_eq!(
            tick_labels(&t, s),
            ["-0.02", "-0.01", "0.00", "0.01", "0.02"]
        );
    }
}
