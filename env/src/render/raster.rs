//! The analytic rasteriser behind `Fast` and `Default`.
//!
//! Per frame, for every convex mesh of the static model:
//! 1. cull its bounding sphere against the view frustum;
//! 2. classify its faces as front- or back-facing from the eye (one dot
//!    product each, in world space);
//! 3. project the silhouette: every edge between a front and a back face,
//!    directed as the front face walks it. These edges bound the union of
//!    the front faces' projections, which is exactly the screen area the
//!    convex mesh covers. Meshes reaching in front of the near plane
//!    instead contribute each front face clipped to it (their shared edges
//!    cancel in the accumulation);
//! 4. `Default`: accumulate exact area coverage of that outline
//!    ([`super::coverage`]); `Fast`: mark the pixels whose centres it
//!    contains;
//! 5. composite the coverage into a premultiplied RGBA buffer with a
//!    per-pixel depth test (below).
//!
//! Then the ground (below the horizon) or the background fills whatever
//! alpha is left, and `Default` applies [`super::filter`].
//!
//! # Visibility rule (per pixel)
//! Meshes are drawn nearest first (by a lower bound of their distance: the
//! largest of their face-plane distances). Each pixel keeps the inverse
//! depth of its front-most fragment. A new fragment with coverage `alpha`
//! whose inverse depth at the pixel centre is larger (it is nearer) goes
//! *over* what is there; otherwise it goes *under* (into the remaining
//! `1 - A`); within 0.1% of depth the two results blend linearly, so an
//! order flip inside a pixel never makes the frame jump. A fragment that
//! arrives out of order behind a partial front one but in front of an
//! opaque back one is misplaced (it goes under both): the order keeps this
//! rare. The depth of a convex mesh at a pixel centre is the
//! ray's entry point, `min` over its front-facing planes of their inverse
//! depth, exact for boxes; for cylinders only the caps and cut planes are
//! used (a prism's side faces are too many), which puts the side surface
//! at the cap's depth: correct against anything outside the cylinder's
//! depth slab. Interpenetrating boxes (the squares bars) are therefore
//! resolved at each pixel centre; only pixels that an intersection line
//! crosses can be wrong, by at most their split. Partially covered pixels
//! of two abutting meshes composite as independent coverage (the usual
//! analytic-AA seam error, a few levels).

use super::coverage::Coverage;
use super::filter::{Backdrop, PipelineFilter, finish, leaves_image_zero, scratch_len};
use super::model::{LOD_SIDES, Mesh, SceneModel};
use super::span::{self, Depth, Fragment, MAX_DEPTH_PLANES, Pixels};
use crate::camera::Camera;
use crate::frame::Frame;

/// Near plane distance, metres. Points nearer than this are clipped. The
/// near plane's cap (the cross-section of a mesh cut by it) is not drawn:
/// it can only be on screen when the camera is within ~1 mm of a surface,
/// which a valid robot pose (its body around the camera) never allows.
pub const NEAR: f32 = 1e-3;

/// Relative depth difference over which "over" and "under" blend in the
/// per-pixel depth test (1.3 cm at 13 m).
const DEPTH_BLEND: f32 = 1e-3;

/// Largest radial error allowed for cylinder polygons, output pixels.
const CYLINDER_TOLERANCE_PX: f32 = 0.02;

/// The camera in f32, as the hot loops use it.
#[derive(Debug, Clone, Copy)]
struct Cam {
    eye: [f32; 3],
    rows: [[f32; 3]; 3],
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    /// Frustum side planes in camera space `(nx, ny, nz)`, unit length,
    /// inside where `n . p >= 0`.
    sides: [[f32; 3]; 4],
}

impl Cam {
    fn new(c: &Camera) -> Cam {
        let e = c.eye();
        let [fx, fy, cx, cy] = c.intrinsics();
        let [w, h] = c.size();
        let rows = c.axes().map(|a| a.map(|v| v as f32));
        let unit = |n: [f64; 3]| {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n.map(|v| (v / l) as f32)
        };
        // x/z >= -cx/fx, x/z <= (w-cx)/fx, same for y.
        let sides = [
            unit([1.0, 0.0, cx / fx]),
            unit([-1.0, 0.0, (w as f64 - cx) / fx]),
            unit([0.0, 1.0, cy / fy]),
            unit([0.0, -1.0, (h as f64 - cy) / fy]),
        ];
        Cam {
            eye: e.map(|v| v as f32),
            rows,
            fx: fx as f32,
            fy: fy as f32,
            cx: cx as f32,
            cy: cy as f32,
            sides,
        }
    }

    #[inline]
    fn to_cam(self, p: [f32; 3]) -> [f32; 3] {
        let d = [p[0] - self.eye[0], p[1] - self.eye[1], p[2] - self.eye[2]];
        self.rows.map(|r| r[0] * d[0] + r[1] * d[1] + r[2] * d[2])
    }

    #[inline]
    fn project(self, c: [f32; 3]) -> [f32; 2] {
        let iz = 1.0 / c[2];
        [self.fx * c[0] * iz + self.cx, self.fy * c[1] * iz + self.cy]
    }
}

/// A mesh to draw this frame.
#[derive(Debug, Clone, Copy)]
struct Item {
    key: f32,
    object: u32,
    lod: u32,
    piece: u32,
}

/// Per-frame buffers of the analytic rasteriser (allocated once).
#[derive(Debug, Clone)]
pub struct Raster {
    w: usize,
    h: usize,
    cov: Coverage,
    /// Coverage alpha per pixel (the premultiplied colour is in `image`).
    alpha: Vec<f32>,
    /// Pixel-centre x coordinates `0.5, 1.5, ...` of a row.
    xs: Vec<f32>,
    /// A row of full coverage (point sampling).
    ones: Vec<f32>,
    /// Inverse depth of the front-most fragment per pixel (0: none).
    depth: Vec<f32>,
    /// Premultiplied colour (0-255) as three planes (R, G, B, each `w * h`,
    /// row-major), composited in place and then filtered; and a scratch
    /// image of the same size.
    image: Vec<f32>,
    tmp: Vec<f32>,
    /// The colour behind each row (ground, background or their blend).
    backdrop: Vec<[f32; 3]>,
    /// Rows no fragment touched since they were last cleared: their colour,
    /// alpha and depth are all zero (so only touched rows are cleared).
    empty: Vec<bool>,
    /// The colour planes are all zero (the filter zeroed them).
    image_zero: bool,
    /// Chunk width of the compositing kernel ([`span::lanes`]).
    lanes: usize,
    cam_verts: Vec<[f32; 3]>,
    proj: Vec<[f32; 2]>,
    stamp: Vec<u32>,
    now: u32,
    front: Vec<bool>,
    items: Vec<Item>,
    poly: Vec<[f32; 3]>,
    poly2: Vec<[f32; 3]>,
}

impl Raster {
    /// Buffers for `w x h` frames and meshes of up to `max_verts` vertices.
    pub fn new(w: usize, h: usize, max_verts: usize) -> Raster {
        Raster {
            w,
            h,
            cov: Coverage::new(w, h),
            alpha: vec![0.0; w * h],
            xs: (0..w).map(|x| x as f32 + 0.5).collect(),
            ones: vec![1.0; w],
            depth: vec![0.0; w * h],
            image: vec![0.0; 3 * w * h],
            tmp: vec![0.0; scratch_len(w, h)],
            backdrop: vec![[0.0; 3]; h],
            empty: vec![true; h],
            image_zero: true,
            lanes: span::lanes(),
            cam_verts: vec![[0.0; 3]; max_verts],
            proj: vec![[0.0; 2]; max_verts],
            stamp: vec![0; max_verts],
            now: 0,
            front: Vec::with_capacity(1024),
            items: Vec::with_capacity(64),
            poly: Vec::with_capacity(1100),
            poly2: Vec::with_capacity(1100),
        }
    }

    /// `[w, h]` of the frames these buffers are for.
    pub fn size(&self) -> [usize; 2] {
        [self.w, self.h]
    }

    /// Grows the per-vertex buffers to meshes of up to `max_verts` vertices
    /// (new vertex stamps are 0, which no frame uses).
    pub fn reserve_verts(&mut self, max_verts: usize) {
        if self.stamp.len() < max_verts {
            self.cam_verts.resize(max_verts, [0.0; 3]);
            self.proj.resize(max_verts, [0.0; 2]);
            self.stamp.resize(max_verts, 0);
        }
    }

    /// The planar float image (R, G, B planes of `w * h`) and the scratch
    /// of [`finish`], for other renderers that share the final filter.
    pub fn image_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        // The caller may write anywhere.
        self.empty.fill(false);
        self.image_zero = false;
        (&mut self.image, &mut self.tmp)
    }

    /// Renders `model` seen by `cam`: with `filter`, exact coverage plus the
    /// pipeline filter (`Default`); without, point samples (`Fast`).
    pub fn render(
        &mut self,
        model: &SceneModel,
        cam: &Camera,
        (ground, background): ([f32; 3], [f32; 3]),
        filter: Option<&PipelineFilter>,
        out: &mut Frame,
    ) {
        self.clear();
        let c = Cam::new(cam);
        self.collect(model, &c);
        let antialias = filter.is_some();
        for k in 0..self.items.len() {
            let it = self.items[k];
            let obj = &model.objects[it.object as usize];
            let mesh = &obj.lods[it.lod as usize][it.piece as usize];
            let rgb = obj.rgb;
            self.draw(mesh, &c, rgb, antialias);
        }
        // Ground below the horizon, background above; exact per-row split.
        let horizon = cam.horizon_row() as f32;
        for y in 0..self.h {
            let gf = if antialias {
                (y as f32 + 1.0 - horizon).clamp(0.0, 1.0)
            } else if y as f32 + 0.5 > horizon {
                1.0
            } else {
                0.0
            };
            self.backdrop[y] = std::array::from_fn(|i| gf * ground[i] + (1.0 - gf) * background[i]);
        }
        let backdrop = Backdrop {
            alpha: &self.alpha,
            rows: &self.backdrop,
            empty: &self.empty,
        };
        finish(
            &mut self.image,
            &mut self.tmp,
            self.w,
            self.h,
            Some(backdrop),
            filter,
            out.as_bytes_mut(),
        );
        self.image_zero = leaves_image_zero(self.w, self.h, filter);
        if !self.image_zero {
            // E.g. the unfiltered path composites the backdrop into the
            // image in place: every row needs clearing next time.
            self.empty.fill(false);
        }
    }

    /// Zeroes the colour (unless the filter did), alpha and depth of the
    /// rows touched since the last clear (runs of consecutive rows at once).
    fn clear(&mut self) {
        let (w, h, n) = (self.w, self.h, self.w * self.h);
        let mut y = 0;
        while y < h {
            if self.empty[y] {
                y += 1;
                continue;
            }
            let start = y;
            while y < h && !self.empty[y] {
                self.empty[y] = true;
                y += 1;
            }
            let rows = start * w..y * w;
            if !self.image_zero {
                for c in 0..3 {
                    self.image[c * n + rows.start..c * n + rows.end].fill(0.0);
                }
            }
            self.alpha[rows.clone()].fill(0.0);
            self.depth[rows].fill(0.0);
        }
    }

    /// The meshes `cam` would draw, in drawing order, as `(scene object
    /// index, piece)` (diagnostics).
    pub fn draw_order(&mut self, model: &SceneModel, cam: &Camera) -> Vec<(usize, usize)> {
        self.collect(model, &Cam::new(cam));
        self.items
            .iter()
            .map(|it| (model.objects[it.object as usize].index, it.piece as usize))
            .collect()
    }

    /// Culls, picks levels of detail and sorts the meshes nearest first.
    fn collect(&mut self, model: &SceneModel, c: &Cam) {
        self.items.clear();
        for (oi, obj) in model.objects.iter().enumerate() {
            let lod = if obj.cylinder_radius > 0.0 {
                // Any level's bounding sphere (they nearly coincide) sets the
                // distance, hence the projected radius.
                let m = &obj.lods[obj.lods.len() - 1];
                let d = m
                    .iter()
                    .map(|m| c.to_cam(m.centre)[2] - m.radius)
                    .fold(f32::INFINITY, f32::min)
                    .max(NEAR);
                let r_px = obj.cylinder_radius * c.fx.max(c.fy) / d;
                // Radial error ~ r pi^2 / (4 n^2) for the midway polygon.
                let need = std::f32::consts::PI * (r_px / (4.0 * CYLINDER_TOLERANCE_PX)).sqrt();
                LOD_SIDES
                    .iter()
                    .position(|&n| n as f32 >= need)
                    .unwrap_or(LOD_SIDES.len() - 1)
                    .min(obj.lods.len() - 1)
            } else {
                0
            };
            for (pi, m) in obj.lods[lod].iter().enumerate() {
                let cc = c.to_cam(m.centre);
                if cc[2] + m.radius < NEAR {
                    continue;
                }
                if c.sides
                    .iter()
                    .any(|s| s[0] * cc[0] + s[1] * cc[1] + s[2] * cc[2] < -m.radius)
                {
                    continue;
                }
                self.items.push(Item {
                    key: distance_bound(m, c.eye),
                    object: oi as u32,
                    lod: lod as u32,
                    piece: pi as u32,
                });
            }
        }
        self.items.sort_unstable_by(|a, b| a.key.total_cmp(&b.key));
    }

    fn next_stamp(&mut self) -> u32 {
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.stamp.fill(0);
            self.now = 1;
        }
        self.now
    }

    #[inline]
    fn projected(&mut self, m: &Mesh, c: &Cam, v: usize, now: u32) -> [f32; 2] {
        if self.stamp[v] != now {
            self.stamp[v] = now;
            self.proj[v] = c.project(c.to_cam(m.verts[v]));
        }
        self.proj[v]
    }

    fn draw(&mut self, m: &Mesh, c: &Cam, rgb: [f32; 3], antialias: bool) {
        self.front.clear();
        let e = c.eye;
        self.front.extend(
            m.planes
                .iter()
                .map(|p| p[0] * e[0] + p[1] * e[1] + p[2] * e[2] - p[3] > 0.0),
        );
        let depth = self.depth_planes(m, c);
        let cc = c.to_cam(m.centre);
        let mut near_clip = false;
        if cc[2] - m.radius < NEAR {
            for (cv, &v) in self.cam_verts.iter_mut().zip(&m.verts) {
                *cv = c.to_cam(v);
                near_clip |= cv[2] < NEAR;
            }
        }
        if !near_clip {
            let now = self.next_stamp();
            for e in &m.edges {
                let fa = self.front[e[2] as usize];
                let fb = e[3] != u32::MAX && self.front[e[3] as usize];
                if fa == fb {
                    continue;
                }
                let (a, b) = if fa { (e[0], e[1]) } else { (e[1], e[0]) };
                let pa = self.projected(m, c, a as usize, now);
                let pb = self.projected(m, c, b as usize, now);
                if antialias {
                    self.cov.line(pa, pb);
                } else {
                    self.cov.centre_line(pa, pb);
                }
            }
            self.composite(rgb, &depth, antialias);
            return;
        }
        // Near-plane path: each front face clipped to z >= NEAR.
        for f in 0..m.planes.len() {
            if !self.front[f] {
                continue;
            }
            let (s, t) = (m.loop_starts[f] as usize, m.loop_starts[f + 1] as usize);
            self.poly.clear();
            self.poly
                .extend(m.loops[s..t].iter().map(|&v| self.cam_verts[v as usize]));
            clip_near(&self.poly, &mut self.poly2);
            let n = self.poly2.len();
            if n < 3 {
                continue;
            }
            for i in 0..n {
                let pa = c.project(self.poly2[i]);
                let pb = c.project(self.poly2[(i + 1) % n]);
                if antialias {
                    self.cov.line(pa, pb);
                } else {
                    self.cov.centre_line(pa, pb);
                }
            }
            // Point sampling takes one convex outline at a time.
            if !antialias {
                self.composite(rgb, &depth, false);
            }
        }
        if antialias {
            self.composite(rgb, &depth, true);
        }
    }

    /// Inverse-depth planes of the front-facing depth faces, in output
    /// pixel coordinates.
    fn depth_planes(&self, m: &Mesh, c: &Cam) -> Depth {
        // Depth range: exact from the vertices for small meshes, else the
        // bounding sphere.
        let cz = c.to_cam(m.centre)[2];
        let (mut zmin, mut zmax) = (cz - m.radius, cz + m.radius);
        if m.verts.len() <= 64 {
            (zmin, zmax) = m
                .verts
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                    let z = c.to_cam(v)[2];
                    (a.min(z), b.max(z))
                });
        }
        let mut d = Depth {
            n: 0,
            lo: 1.0 / zmax.max(NEAR),
            hi: 1.0 / zmin.max(NEAR),
            a: [0.0; MAX_DEPTH_PLANES],
            b: [0.0; MAX_DEPTH_PLANES],
            c: [0.0; MAX_DEPTH_PLANES],
        };
        for &f in &m.depth_faces {
            if d.n == MAX_DEPTH_PLANES {
                break;
            }
            if !self.front[f as usize] {
                continue;
            }
            let p = m.planes[f as usize];
            let n = [p[0], p[1], p[2]];
            let nc = c.rows.map(|r| r[0] * n[0] + r[1] * n[1] + r[2] * n[2]);
            let kc = p[3] - (n[0] * c.eye[0] + n[1] * c.eye[1] + n[2] * c.eye[2]);
            if kc > -1e-7 {
                continue;
            }
            // n_c . (xn, yn, 1) / kc with xn = (x - cx)/fx, yn = (y - cy)/fy.
            d.a[d.n] = nc[0] / (c.fx * kc);
            d.b[d.n] = nc[1] / (c.fy * kc);
            d.c[d.n] = (nc[2] - nc[0] * c.cx / c.fx - nc[1] * c.cy / c.fy) / kc;
            d.n += 1;
        }
        if d.n == 0 {
            // No usable plane (seen edge-on): the nearest bounding-sphere
            // depth, a constant.
            let z = (c.to_cam(m.centre)[2] - m.radius).max(NEAR);
            d.c[0] = 1.0 / z;
            d.n = 1;
        }
        d
    }

    /// Drains the coverage buffer into the colour buffer with the depth test.
    fn composite(&mut self, rgb: [f32; 3], d: &Depth, antialias: bool) {
        let (w, n) = (self.w, self.w * self.h);
        let (rp, rest) = self.image.split_at_mut(n);
        let (gp, bp) = rest.split_at_mut(n);
        let (pa, depth, xs, empty) = (&mut self.alpha, &mut self.depth, &self.xs, &mut self.empty);
        // The blend band in inverse depth: DEPTH_BLEND relative to the
        // mesh's farthest point (a per-mesh constant keeps a division out
        // of the loop; nearer parts get a relatively narrower band).
        let frag = Fragment {
            depth: d,
            rgb,
            blend: 0.5 / (DEPTH_BLEND * d.lo.max(1e-12)),
        };
        let mut span = |r: usize, x0: usize, alphas: &[f32]| {
            empty[r] = false;
            let range = r * w + x0..r * w + x0 + alphas.len();
            let px = Pixels {
                r: &mut rp[range.clone()],
                g: &mut gp[range.clone()],
                b: &mut bp[range.clone()],
                alpha: &mut pa[range.clone()],
                depth: &mut depth[range],
            };
            span::composite(&frag, r as f32 + 0.5, &xs[x0..], alphas, px);
        };
        if antialias {
            self.cov.drain(self.lanes, &mut span);
        } else {
            let ones = &self.ones;
            self.cov
                .drain_centres(|r, x0, x1| span(r, x0, &ones[..x1 - x0]));
        }
    }
}

/// A lower bound of the distance from `eye` to a mesh, tight for the thesis
/// shapes: the largest signed distance to its depth-face planes (for a
/// convex mesh every such plane distance is at most the true distance; for
/// a box or a wall seen face-on it is the distance itself), or the bounding
/// sphere's bound when larger.
fn distance_bound(m: &Mesh, e: [f32; 3]) -> f32 {
    let d = [e[0] - m.centre[0], e[1] - m.centre[1], e[2] - m.centre[2]];
    let mut key = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - m.radius;
    for &f in &m.depth_faces {
        let p = m.planes[f as usize];
        key = key.max(p[0] * e[0] + p[1] * e[1] + p[2] * e[2] - p[3]);
    }
    key
}

/// Sutherland-Hodgman clip of a camera-space polygon to `z >= NEAR`.
fn clip_near(poly: &[[f32; 3]], out: &mut Vec<[f32; 3]>) {
    out.clear();
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let (ia, ib) = (a[2] >= NEAR, b[2] >= NEAR);
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (NEAR - a[2]) / (b[2] - a[2]);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), NEAR]);
        }
    }
}
