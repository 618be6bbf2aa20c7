//! Exact area coverage of polygons on the output pixel grid, by signed-area
//! accumulation (the font-rs scheme: every edge adds, per row it crosses,
//! the signed area it sweeps into the cells it touches; a prefix sum along
//! the row gives the covered fraction of each pixel). Per row the cells
//! touched by downward and by upward edges are tracked as two intervals, so
//! the prefix sum runs over the edge cells only and the interior between
//! them is a constant (full) span.
//!
//! The same buffer also collects, for one-sample-per-pixel rendering, the
//! polygon's horizontal extent at each row centre.

/// `floor` for `x >= 0` without a libm call (the baseline x86-64 target
/// has no rounding instruction).
#[inline]
fn floor_pos(x: f32) -> f32 {
    (x as i32) as f32
}

/// `ceil` for `x >= 0`.
#[inline]
fn ceil_pos(x: f32) -> f32 {
    let t = (x as i32) as f32;
    if t < x { t + 1.0 } else { t }
}

/// Per-row interval of touched cells (`lo > hi` when empty).
#[derive(Debug, Clone, Copy)]
struct Interval {
    lo: i32,
    hi: i32,
}

impl Interval {
    const EMPTY: Interval = Interval {
        lo: i32::MAX,
        hi: i32::MIN,
    };

    #[inline]
    fn add(&mut self, lo: i32, hi: i32) {
        self.lo = self.lo.min(lo);
        self.hi = self.hi.max(hi);
    }

    fn is_empty(&self) -> bool {
        self.lo > self.hi
    }
}

/// Coverage accumulation buffer for a `width x height` pixel grid.
#[derive(Debug, Clone)]
pub struct Coverage {
    width: usize,
    height: usize,
    stride: usize,
    cells: Vec<f32>,
    down: Vec<Interval>,
    up: Vec<Interval>,
    /// Row extents at the row centres for point sampling: `[min x, max x]`.
    centre_x: Vec<[f32; 2]>,
    rows: (usize, usize),
    /// One row of coverage values (scratch of `drain`).
    alphas: Vec<f32>,
}

impl Coverage {
    /// An empty buffer.
    pub fn new(width: usize, height: usize) -> Coverage {
        let stride = width + 2;
        Coverage {
            width,
            height,
            stride,
            cells: vec![0.0; stride * height],
            down: vec![Interval::EMPTY; height],
            up: vec![Interval::EMPTY; height],
            centre_x: vec![[f32::INFINITY, f32::NEG_INFINITY]; height],
            rows: (usize::MAX, 0),
            alphas: vec![0.0; stride],
        }
    }

    /// Adds a directed edge (output-pixel coordinates). Closed loops of
    /// edges give the coverage of the area they enclose (either winding).
    pub fn line(&mut self, p0: [f32; 2], p1: [f32; 2]) {
        if !(p0[0].is_finite() && p0[1].is_finite() && p1[0].is_finite() && p1[1].is_finite()) {
            return;
        }
        let w = self.width as f32;
        let h = self.height as f32;
        if (p0[1] <= 0.0 && p1[1] <= 0.0) || (p0[1] >= h && p1[1] >= h) {
            // Entirely above or below the image: no row is crossed.
            return;
        }
        if (0.0..=w).contains(&p0[0]) && (0.0..=w).contains(&p1[0]) {
            self.segment(p0, p1);
            return;
        }
        // Split at x = 0 and x = w; the outside parts are clamped onto the
        // border, which keeps each row's crossing sums (and so the coverage
        // inside the image) exact.
        let dx = p1[0] - p0[0];
        let mut ts = [0.0f32, 1.0, 1.0, 1.0];
        let mut n = 1;
        for xb in [0.0, w] {
            if (p0[0] - xb) * (p1[0] - xb) < 0.0 {
                ts[n] = (xb - p0[0]) / dx;
                n += 1;
            }
        }
        ts[n] = 1.0;
        ts[1..n].sort_by(f32::total_cmp);
        let at = |t: f32| -> [f32; 2] {
            let x = if t == 0.0 {
                p0[0]
            } else if t == 1.0 {
                p1[0]
            } else {
                p0[0] + dx * t
            };
            let y = if t == 0.0 {
                p0[1]
            } else if t == 1.0 {
                p1[1]
            } else {
                p0[1] + (p1[1] - p0[1]) * t
            };
            [x.clamp(0.0, w), y]
        };
        let mut a = at(ts[0]);
        for &t in &ts[1..=n] {
            let b = at(t);
            self.segment(a, b);
            a = b;
        }
    }

    /// font-rs's line accumulation for a segment with `0 <= x <= width`.
    fn segment(&mut self, p0: [f32; 2], p1: [f32; 2]) {
        if p0[1] == p1[1] {
            return;
        }
        let (dir, a, b) = if p0[1] < p1[1] {
            (1.0f32, p0, p1)
        } else {
            (-1.0, p1, p0)
        };
        let h = self.height as f32;
        if b[1] <= 0.0 || a[1] >= h {
            return;
        }
        let w = self.width as f32;
        let dxdy = (b[0] - a[0]) / (b[1] - a[1]);
        let ys = a[1].max(0.0);
        let ye = b[1].min(h);
        let mut x = (a[0] + (ys - a[1]) * dxdy).clamp(0.0, w);
        let r0 = ys as usize;
        let r1 = (ceil_pos(ye) as usize).min(self.height);
        self.rows.0 = self.rows.0.min(r0);
        self.rows.1 = self.rows.1.max(r1);
        if dxdy == 0.0 {
            self.vertical(x, dir, ys, ye, r0, r1);
            return;
        }
        let intervals = if dir > 0.0 {
            &mut self.down
        } else {
            &mut self.up
        };
        for (r, interval) in intervals.iter_mut().enumerate().take(r1).skip(r0) {
            // `min`/`max` by comparison: `ys`, `ye` are finite.
            let (top, bottom) = (r as f32, (r + 1) as f32);
            let dy = if ye < bottom { ye } else { bottom } - if ys > top { ys } else { top };
            if dy <= 0.0 {
                continue;
            }
            let xnext = (x + dxdy * dy).clamp(0.0, w);
            let d = dy * dir;
            let (x0, x1) = if x < xnext { (x, xnext) } else { (xnext, x) };
            let x0f = floor_pos(x0);
            let x0i = x0f as i32;
            let x1c = ceil_pos(x1);
            let x1i = x1c as i32;
            let line = &mut self.cells[r * self.stride..(r + 1) * self.stride];
            let i0 = x0i as usize;
            let hi = if x1i <= x0i + 1 {
                // The edge stays within one cell column.
                let xmf = 0.5 * (x + xnext) - x0f;
                line[i0] += d - d * xmf;
                line[i0 + 1] += d * xmf;
                x0i + 1
            } else {
                let s = (x1 - x0).recip();
                let x0r = x0 - x0f;
                let a0 = 0.5 * s * (1.0 - x0r) * (1.0 - x0r);
                let x1r = x1 - x1c + 1.0;
                let am = 0.5 * s * x1r * x1r;
                line[i0] += d * a0;
                if x1i == x0i + 2 {
                    line[i0 + 1] += d * (1.0 - a0 - am);
                } else {
                    let a1 = s * (1.5 - x0r);
                    line[i0 + 1] += d * (a1 - a0);
                    for c in line.iter_mut().take(x1i as usize - 1).skip(i0 + 2) {
                        *c += d * s;
                    }
                    let a2 = a1 + (x1i - x0i - 3) as f32 * s;
                    line[x1i as usize - 1] += d * (1.0 - a2 - am);
                }
                line[x1i as usize] += d * am;
                x1i
            };
            interval.add(x0i, hi);
            x = xnext;
        }
    }

    /// [`Coverage::segment`] for an edge of constant `x` (the projection of
    /// a vertical edge under a level camera) over rows `r0..r1`, clipped to
    /// `ys..ye`: every row adds to the same two cells, the full rows the
    /// same amounts. The arithmetic per row is the general loop's with
    /// `xnext = x`, so the cells get the same values.
    fn vertical(&mut self, x: f32, dir: f32, ys: f32, ye: f32, r0: usize, r1: usize) {
        let x0f = floor_pos(x);
        let x0i = x0f as i32;
        let i0 = x0i as usize;
        let xmf = 0.5 * (x + x) - x0f;
        let (full0, full1) = (dir - dir * xmf, dir * xmf);
        let intervals = if dir > 0.0 {
            &mut self.down
        } else {
            &mut self.up
        };
        for (r, interval) in intervals.iter_mut().enumerate().take(r1).skip(r0) {
            let (top, bottom) = (r as f32, (r + 1) as f32);
            let cell = r * self.stride + i0;
            if top >= ys && bottom <= ye {
                // A full row: dy = 1, d = dir.
                self.cells[cell] += full0;
                self.cells[cell + 1] += full1;
            } else {
                let dy = bottom.min(ye) - top.max(ys);
                if dy <= 0.0 {
                    continue;
                }
                let d = dy * dir;
                self.cells[cell] += d - d * xmf;
                self.cells[cell + 1] += d * xmf;
            }
            interval.add(x0i, x0i + 1);
        }
    }

    /// Visits the coverage row by row, then clears what it read:
    /// `visit(row, x0, alphas)` gets the covered fraction of pixels
    /// `x0..x0 + alphas.len()` (the row's edge cells by prefix sum, the
    /// interior between them as the constant running sum). Each span is
    /// widened with zero coverage to start and end at multiples of `align`
    /// (or at the row's end), for kernels that work in chunks.
    pub fn drain(&mut self, align: usize, mut visit: impl FnMut(usize, usize, &[f32])) {
        let align = align.max(1);
        let (r0, r1) = self.rows;
        self.rows = (usize::MAX, 0);
        if r0 >= r1 {
            return;
        }
        let wi = self.width as i32;
        for r in r0..r1 {
            let (a, b) = (self.down[r], self.up[r]);
            self.down[r] = Interval::EMPTY;
            self.up[r] = Interval::EMPTY;
            let mut iv = [a, b];
            if iv[0].is_empty() {
                iv.swap(0, 1);
            }
            if iv[0].is_empty() {
                continue;
            }
            let count = if iv[1].is_empty() {
                1
            } else {
                if iv[1].lo < iv[0].lo {
                    iv.swap(0, 1);
                }
                if iv[1].lo <= iv[0].hi + 1 {
                    iv[0].hi = iv[0].hi.max(iv[1].hi);
                    1
                } else {
                    2
                }
            };
            let line = &mut self.cells[r * self.stride..(r + 1) * self.stride];
            let alphas = &mut self.alphas;
            let mut acc = 0.0f32;
            let mut next = iv[0].lo;
            for v in &iv[..count] {
                if v.lo > next {
                    let alpha = acc.abs().min(1.0);
                    alphas[next as usize..v.lo as usize].fill(alpha);
                }
                for x in v.lo..=v.hi {
                    let c = &mut line[x as usize];
                    acc += *c;
                    *c = 0.0;
                    alphas[x as usize] = acc.abs().min(1.0);
                }
                next = v.hi + 1;
            }
            let (x0, x1) = (iv[0].lo.min(wi) as usize, next.min(wi) as usize);
            if x1 > x0 {
                let (p0, p1) = (x0 - x0 % align, x1.next_multiple_of(align).min(self.width));
                alphas[p0..x0].fill(0.0);
                alphas[x1..p1].fill(0.0);
                visit(r, p0, &alphas[p0..p1]);
            }
        }
    }

    /// Adds a directed edge for point sampling: records its x at every row
    /// centre it crosses (half-open in y, so shared vertices count once).
    pub fn centre_line(&mut self, p0: [f32; 2], p1: [f32; 2]) {
        let (a, b) = if p0[1] <= p1[1] { (p0, p1) } else { (p1, p0) };
        if a[1] >= b[1]
            || !a[1].is_finite()
            || !b[1].is_finite()
            || !a[0].is_finite()
            || !b[0].is_finite()
        {
            return;
        }
        // Rows r with a.y <= r + 0.5 < b.y.
        let r0 = (a[1] - 0.5).ceil().max(0.0);
        let r1 = (b[1] - 0.5).ceil().min(self.height as f32);
        if r0 >= r1 {
            return;
        }
        let (r0, r1) = (r0 as usize, r1 as usize);
        self.rows.0 = self.rows.0.min(r0);
        self.rows.1 = self.rows.1.max(r1);
        let dxdy = (b[0] - a[0]) / (b[1] - a[1]);
        for r in r0..r1 {
            let x = a[0] + (r as f32 + 0.5 - a[1]) * dxdy;
            let e = &mut self.centre_x[r];
            e[0] = e[0].min(x);
            e[1] = e[1].max(x);
        }
    }

    /// Visits, per row, the pixels whose centres lie inside the (convex)
    /// outline given to [`Coverage::centre_line`], then clears it.
    pub fn drain_centres(&mut self, mut visit: impl FnMut(usize, usize, usize)) {
        let (r0, r1) = self.rows;
        self.rows = (usize::MAX, 0);
        let w = self.width as f32;
        for r in r0.min(r1)..r1 {
            let [lo, hi] = self.centre_x[r];
            self.centre_x[r] = [f32::INFINITY, f32::NEG_INFINITY];
            // Pixels x with lo <= x + 0.5 < hi.
            let x0 = (lo - 0.5).ceil().clamp(0.0, w);
            let x1 = (hi - 0.5).ceil().clamp(0.0, w);
            if x1 > x0 {
                visit(r, x0 as usize, x1 as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(poly: &[[f32; 2]], w: usize, h: usize) -> Vec<f32> {
        let mut c = Coverage::new(w, h);
        for i in 0..poly.len() {
            c.line(poly[i], poly[(i + 1) % poly.len()]);
        }
        let mut out = vec![0.0; w * h];
        c.drain(1, |r, x0, a| {
            for (k, &a) in a.iter().enumerate() {
                out[r * w + x0 + k] += a;
            }
        });
        assert!(c.cells.iter().all(|&v| v == 0.0), "buffer not cleared");
        out
    }

    #[test]
    fn triangle_area_is_exact_and_clipped() {
        // Right triangle (1,1)-(9,1)-(1,7): area 24, fully inside.
        let out = raster(&[[1.0, 1.0], [9.0, 1.0], [1.0, 7.0]], 10, 8);
        let total: f32 = out.iter().sum();
        assert!((total - 24.0).abs() < 1e-4, "{total}");
        // Pixel (1, 1) is fully inside, (8, 6) fully outside.
        assert!((out[10 + 1] - 1.0).abs() < 1e-5);
        assert_eq!(out[6 * 10 + 8], 0.0);
        // The same square partly off the image: only the inside part counts.
        let out = raster(&[[-5.0, -5.0], [5.5, -5.0], [5.5, 3.5], [-5.0, 3.5]], 10, 8);
        let total: f32 = out.iter().sum();
        assert!((total - 5.5 * 3.5).abs() < 1e-4, "{total}");
        assert!((out[3 * 10 + 5] - 0.25).abs() < 1e-5);
    }

    #[test]
    fn centre_sampling_covers_centres_only() {
        let mut c = Coverage::new(10, 8);
        let poly = [[1.2, 1.2], [4.6, 1.2], [4.6, 3.4], [1.2, 3.4]];
        for i in 0..4 {
            c.centre_line(poly[i], poly[(i + 1) % 4]);
        }
        let mut got = Vec::new();
        c.drain_centres(|r, x0, x1| got.push((r, x0, x1)));
        // Centres 1.5 and 2.5 in y (rows 1, 2), 1.5..=4.5 in x (columns 1..=4).
        assert_eq!(got, vec![(1, 1, 5), (2, 1, 5)]);
    }
}
