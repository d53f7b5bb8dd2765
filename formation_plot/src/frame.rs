//! The data-to-pixel map of a plot area.

/// A plot area of `width x height` pixels at `(left, top)` showing `[x0, x1] x [y0, y1]` (data
/// units); y grows upwards in data, downwards in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Left edge (px).
    pub left: f64,
    /// Top edge (px).
    pub top: f64,
    /// Width (px).
    pub width: f64,
    /// Height (px).
    pub height: f64,
    /// Data x at the left edge.
    pub x0: f64,
    /// Data x at the right edge.
    pub x1: f64,
    /// Data y at the bottom edge.
    pub y0: f64,
    /// Data y at the top edge.
    pub y1: f64,
}

impl Frame {
    /// Pixel x of data `x`.
    pub fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x0) / (self.x1 - self.x0) * self.width
    }

    /// Pixel y of data `y`.
    pub fn py(&self, y: f64) -> f64 {
        self.top + (self.y1 - y) / (self.y1 - self.y0) * self.height
    }

    /// Pixels per data unit along x.
    pub fn sx(&self) -> f64 {
        self.width / (self.x1 - self.x0)
    }

    /// Pixels per data unit along y.
    pub fn sy(&self) -> f64 {
        self.height / (self.y1 - self.y0)
    }

    /// Right edge (px).
    pub fn right(&self) -> f64 {
        self.left + self.width
    }

    /// Bottom edge (px).
    pub fn bottom(&self) -> f64 {
        self.top + self.height
    }

    /// Whether data point `(x, y)` is inside the shown ranges (edges included).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }

    /// The pixel path of data points through this frame ([`crate::path_data`]).
    pub fn path(&self, pts: &[(f64, f64)]) -> String {
        crate::svg::path_data(pts, |x, y| (self.px(x), self.py(y)))
    }

    /// Plot area `[left, top, width, height]` (px) showing at least `xr x yr` with equal scales
    /// on both axes (circles stay circles): the short side is widened, centred. An empty range
    /// `(a, a)` (or reversed) is taken as `(a - 1, a + 1)`.
    pub fn fit_equal(area: [f64; 4], xr: (f64, f64), yr: (f64, f64)) -> Frame {
        let [left, top, width, height] = area;
        let (x0, x1) = if xr.1 > xr.0 {
            xr
        } else {
            (xr.0 - 1.0, xr.0 + 1.0)
        };
        let (y0, y1) = if yr.1 > yr.0 {
            yr
        } else {
            (yr.0 - 1.0, yr.0 + 1.0)
        };
        let k = (width / (x1 - x0)).min(height / (y1 - y0));
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let (hx, hy) = (0.5 * width / k, 0.5 * height / k);
        Frame {
            left,
            top,
            width,
            height,
            x0: cx - hx,
            x1: cx + hx,
            y0: cy - hy,
            y1: cy + hy,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_frames_keep_the_data() {
        let f = Frame::fit_equal([0.0, 0.0, 400.0, 200.0], (-10.0, 10.0), (-1.0, 1.0));
        assert!((f.sx() - f.sy()).abs() < 1e-9);
        assert_eq!((f.x0, f.x1), (-10.0, 10.0));
        assert!(f.y0 <= -1.0 && f.y1 >= 1.0);
        assert!((f.px(0.0) - 200.0).abs() < 1e-9 && (f.py(0.0) - 100.0).abs() < 1e-9);
        assert!((f.py(f.y1) - f.top).abs() < 1e-9 && (f.py(f.y0) - f.bottom()).abs() < 1e-9);
        assert_eq!(f.right(), 400.0);
        assert!(f.contains(-10.0, 0.0) && !f.contains(-10.1, 0.0));
        let g = Frame::fit_equal([0.0, 0.0, 100.0, 100.0], (2.0, 2.0), (0.0, 4.0));
        assert!(g.x0 <= 1.0 && g.x1 >= 3.0 && (g.sx() - g.sy()).abs() < 1e-9);
    }
}
