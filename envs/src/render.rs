//! A tiny software rasterizer for the native envs' pictures (see [`crate::Env::render`]).
//!
//! Shapes are given in *world pixels*: `x` to the right and `y` **up** from the bottom edge, as
//! Gymnasium's pygame drawings are before their final vertical flip. A pixel is painted when its
//! centre lies inside the shape; no anti-aliasing, so pixels are exactly reproducible and
//! the few colours make small GIFs.

use crate::Frame;

/// An RGB colour.
pub(crate) type Rgb = [u8; 3];

/// An RGB8 picture being drawn.
pub(crate) struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    /// A `width` x `height` canvas filled with `background`.
    pub(crate) fn new(width: u32, height: u32, background: Rgb) -> Self {
        let rgb = background
            .iter()
            .copied()
            .cycle()
            .take(3 * width as usize * height as usize)
            .collect();
        Self { width, height, rgb }
    }

    /// The finished picture.
    pub(crate) fn into_frame(self) -> Frame {
        Frame {
            width: self.width,
            height: self.height,
            rgb: self.rgb,
        }
    }

    /// Paints every pixel whose centre `(cx, cy)` (world coordinates) lies within the bounding
    /// box `[x0, x1] x [y0, y1]` and satisfies `inside`.
    fn fill_where(
        &mut self,
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        color: Rgb,
        inside: impl Fn(f64, f64) -> bool,
    ) {
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
            return;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        // Pixel column i has its centre at x = i + 0.5; world row j (from the bottom) at
        // y = j + 0.5, which is image row height - 1 - j.
        let col0 = (x0 - 0.5).ceil().clamp(0.0, w) as u32;
        let col1 = ((x1 - 0.5).floor() + 1.0).clamp(0.0, w) as u32;
        let row0 = (y0 - 0.5).ceil().clamp(0.0, h) as u32;
        let row1 = ((y1 - 0.5).floor() + 1.0).clamp(0.0, h) as u32;
        for j in row0..row1 {
            let cy = j as f64 + 0.5;
            let row = (self.height - 1 - j) as usize;
            for i in col0..col1 {
                let cx = i as f64 + 0.5;
                if inside(cx, cy) {
                    let k = 3 * (row * self.width as usize + i as usize);
                    self.rgb[k..k + 3].copy_from_slice(&color);
                }
            }
        }
    }

    /// Fills the axis-aligned rectangle `[left, right] x [bottom, top]`.
    pub(crate) fn fill_rect(&mut self, left: f64, right: f64, bottom: f64, top: f64, color: Rgb) {
        self.fill_where((left, right), (bottom, top), color, |_, _| true);
    }

    /// Fills a convex polygon given by its corners in order (either orientation).
    pub(crate) fn fill_convex_polygon(&mut self, corners: &[(f64, f64)], color: Rgb) {
        if corners.len() < 3 {
            return;
        }
        let fold = |f: fn(f64, f64) -> f64, start, pick: fn(&(f64, f64)) -> f64| {
            corners.iter().map(pick).fold(start, f)
        };
        let xs = (
            fold(f64::min, f64::INFINITY, |c| c.0),
            fold(f64::max, f64::NEG_INFINITY, |c| c.0),
        );
        let ys = (
            fold(f64::min, f64::INFINITY, |c| c.1),
            fold(f64::max, f64::NEG_INFINITY, |c| c.1),
        );
        // Inside when the point is on the same side of every edge (or on an edge).
        let edge_sides = |px: f64, py: f64| {
            corners
                .iter()
                .zip(corners.iter().cycle().skip(1))
                .map(move |(a, b)| (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0))
        };
        self.fill_where(xs, ys, color, |px, py| {
            edge_sides(px, py).all(|s| s >= 0.0) || edge_sides(px, py).all(|s| s <= 0.0)
        });
    }

    /// Fills the rectangle `[left, right] x [bottom, top]` (in its own frame) rotated by `angle`
    /// radians counter-clockwise about the origin, then moved by `(dx, dy)`: pygame's
    /// `Vector2.rotate_rad`, as Gymnasium draws its poles and rods.
    pub(crate) fn fill_rotated_rect(
        &mut self,
        (left, right, bottom, top): (f64, f64, f64, f64),
        angle: f64,
        (dx, dy): (f64, f64),
        color: Rgb,
    ) {
        let (sin, cos) = angle.sin_cos();
        let corners = [(left, bottom), (left, top), (right, top), (right, bottom)]
            .map(|(x, y)| (x * cos - y * sin + dx, x * sin + y * cos + dy));
        self.fill_convex_polygon(&corners, color);
    }

    /// Fills the disc of radius `radius` around `(cx, cy)`.
    pub(crate) fn fill_circle(&mut self, (cx, cy): (f64, f64), radius: f64, color: Rgb) {
        let r2 = radius * radius;
        self.fill_where(
            (cx - radius, cx + radius),
            (cy - radius, cy + radius),
            color,
            |px, py| (px - cx).powi(2) + (py - cy).powi(2) <= r2,
        );
    }

    /// Draws a horizontal line one pixel thick across the whole canvas at height `y`.
    pub(crate) fn hline(&mut self, y: f64, color: Rgb) {
        let row = y.floor();
        self.fill_rect(0.0, self.width as f64, row, row + 1.0, color);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BLACK: Rgb = [0, 0, 0];
    const WHITE: Rgb = [255, 255, 255];

    fn painted(frame: &Frame) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for y in 0..frame.height {
            for x in 0..frame.width {
                if frame.pixel(x, y) != WHITE {
                    out.push((x, y));
                }
            }
        }
        out
    }

    #[test]
    fn rect_lands_bottom_up() {
        let mut c = Canvas::new(4, 3, WHITE);
        c.fill_rect(1.0, 3.0, 0.0, 1.0, BLACK);
        // World row 0 is the bottom image row (y = 2).
        assert_eq!(painted(&c.into_frame()), vec![(1, 2), (2, 2)]);
    }

    #[test]
    fn rotated_rect_quarter_turn() {
        let mut c = Canvas::new(10, 10, WHITE);
        // A 1-wide, 4-long bar along +x, turned a quarter counter-clockwise: along +y.
        c.fill_rotated_rect(
            (0.0, 4.0, -0.5, 0.5),
            std::f64::consts::FRAC_PI_2,
            (5.0, 5.0),
            BLACK,
        );
        let px = painted(&c.into_frame());
        assert!(px.iter().all(|&(x, _)| x == 4 || x == 5), "{px:?}");
        assert!(px.iter().all(|&(_, y)| y <= 4), "{px:?}");
        assert!(px.len() >= 4, "{px:?}");
    }

    #[test]
    fn circle_area_is_about_pi_r2() {
        let mut c = Canvas::new(40, 40, WHITE);
        c.fill_circle((20.0, 20.0), 10.0, BLACK);
        let n = painted(&c.into_frame()).len() as f64;
        assert!((n - std::f64::consts::PI * 100.0).abs() < 15.0, "{n}");
    }

    #[test]
    fn shapes_off_canvas_are_clipped() {
        let mut c = Canvas::new(5, 5, WHITE);
        c.fill_circle((-100.0, 3.0), 2.0, BLACK);
        c.fill_rect(-10.0, 100.0, 2.0, 3.0, BLACK);
        c.fill_circle((f64::NAN, 0.0), 2.0, BLACK);
        assert_eq!(painted(&c.into_frame()).len(), 5);
    }
}
