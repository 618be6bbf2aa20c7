//! Convex polyhedra in f64, built once per renderer: boxes, cylinders as
//! N-gon prisms, and clipping by planes (ground clip and the static trimming
//! of interpenetrating objects).

use std::collections::HashMap;

/// A point or vector in world coordinates, metres.
pub type V3 = [f64; 3];

pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// A planar face: outward unit `normal`, plane `normal . x = offset`, and its
/// vertex loop, counter-clockwise seen from outside.
#[derive(Debug, Clone)]
pub struct Face {
    /// Outward unit normal.
    pub normal: V3,
    /// Plane offset: points `x` of the plane satisfy `normal . x = offset`.
    pub offset: f64,
    /// Vertex indices, counter-clockwise seen from outside.
    pub verts: Vec<usize>,
    /// Whether the face's plane is used as the object's depth proxy (all box
    /// faces, prism caps and cut faces; not the many side faces of a prism).
    pub depth: bool,
}

/// An edge between two faces: face `fa` walks it `a -> b`, face `fb` walks
/// `b -> a`.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    /// First vertex.
    pub a: usize,
    /// Second vertex.
    pub b: usize,
    /// Face containing the directed edge `a -> b`.
    pub fa: usize,
    /// Face containing `b -> a` (`usize::MAX` if the mesh is open there).
    pub fb: usize,
}

/// A closed convex polyhedron.
#[derive(Debug, Clone)]
pub struct Polyhedron {
    /// Vertices in world coordinates.
    pub verts: Vec<V3>,
    /// Faces with outward normals.
    pub faces: Vec<Face>,
}

/// Relative tolerance of plane tests, metres.
const EPS: f64 = 1e-9;

impl Polyhedron {
    /// A box with half extents `half` in its local frame, placed by `to_world`.
    pub fn cuboid(half: V3, to_world: impl Fn(V3) -> V3) -> Polyhedron {
        let mut verts = Vec::with_capacity(8);
        for i in 0..8 {
            let s = |bit: usize| if i & bit != 0 { 1.0 } else { -1.0 };
            verts.push(to_world([s(1) * half[0], s(2) * half[1], s(4) * half[2]]));
        }
        // Faces by the bit that is fixed: -x, +x, -y, +y, -z, +z.
        let loops = vec![
            vec![0, 2, 6, 4],
            vec![1, 3, 7, 5],
            vec![0, 1, 5, 4],
            vec![2, 3, 7, 6],
            vec![0, 1, 3, 2],
            vec![4, 5, 7, 6],
        ];
        Polyhedron::from_loops(verts, loops.into_iter().map(|l| (l, true)).collect())
    }

    /// A cylinder of `radius` along its local y axis (parry's convention),
    /// `-half_height..half_height`, as an `n`-gon prism placed by `to_world`.
    ///
    /// The polygon's vertices lie at `2 r / (1 + cos(pi/n))`, so the true
    /// circle runs midway between the polygon's vertices and its edge
    /// midpoints: the largest radial error is `r (1 - cos(pi/n)) / (1 +
    /// cos(pi/n)) ~ r pi^2 / (4 n^2)`, half that of an inscribed polygon.
    pub fn prism(
        radius: f64,
        half_height: f64,
        n: usize,
        to_world: impl Fn(V3) -> V3,
    ) -> Polyhedron {
        let n = n.max(3);
        let c = (std::f64::consts::PI / n as f64).cos();
        let rv = 2.0 * radius / (1.0 + c);
        let mut verts = Vec::with_capacity(2 * n);
        for k in 0..n {
            let t = std::f64::consts::TAU * k as f64 / n as f64;
            verts.push(to_world([rv * t.cos(), -half_height, rv * t.sin()]));
            verts.push(to_world([rv * t.cos(), half_height, rv * t.sin()]));
        }
        let mut loops = Vec::with_capacity(n + 2);
        loops.push(((0..n).map(|k| 2 * k).collect(), true));
        loops.push(((0..n).map(|k| 2 * k + 1).collect(), true));
        for k in 0..n {
            let j = (k + 1) % n;
            loops.push((vec![2 * k, 2 * j, 2 * j + 1, 2 * k + 1], false));
        }
        Polyhedron::from_loops(verts, loops)
    }

    /// Builds faces from vertex loops (any winding), orienting each loop
    /// counter-clockwise around its outward normal. Convexity makes the
    /// vertex centroid an interior point to orient against.
    fn from_loops(verts: Vec<V3>, loops: Vec<(Vec<usize>, bool)>) -> Polyhedron {
        let centre = centroid(&verts);
        let faces = loops
            .into_iter()
            .filter_map(|(mut l, depth)| {
                let mut n = [0.0; 3];
                let mut fc = [0.0; 3];
                for (i, &a) in l.iter().enumerate() {
                    let p = verts[a];
                    let q = verts[l[(i + 1) % l.len()]];
                    // Newell's method: robust for any planar polygon.
                    n[0] += (p[1] - q[1]) * (p[2] + q[2]);
                    n[1] += (p[2] - q[2]) * (p[0] + q[0]);
                    n[2] += (p[0] - q[0]) * (p[1] + q[1]);
                    fc = add(fc, p);
                }
                let len = norm(n);
                if l.len() < 3 || len <= 0.0 {
                    return None;
                }
                let mut n = scale(n, 1.0 / len);
                fc = scale(fc, 1.0 / l.len() as f64);
                if dot(n, sub(fc, centre)) < 0.0 {
                    l.reverse();
                    n = scale(n, -1.0);
                }
                Some(Face {
                    normal: n,
                    offset: dot(n, fc),
                    verts: l,
                    depth,
                })
            })
            .collect();
        Polyhedron { verts, faces }
    }

    /// The vertex centroid (an interior point of a convex polyhedron).
    pub fn centroid(&self) -> V3 {
        centroid(&self.verts)
    }

    /// Enclosed volume, cubic metres.
    pub fn volume(&self) -> f64 {
        let c = self.centroid();
        let mut v = 0.0;
        for f in &self.faces {
            let p0 = sub(self.verts[f.verts[0]], c);
            for w in f.verts[1..].windows(2) {
                let p1 = sub(self.verts[w[0]], c);
                let p2 = sub(self.verts[w[1]], c);
                v += dot(p0, cross(p1, p2));
            }
        }
        v / 6.0
    }

    /// `true` when `p` is inside or within `tol` metres outside every face.
    pub fn contains(&self, p: V3, tol: f64) -> bool {
        self.faces
            .iter()
            .all(|f| dot(f.normal, p) - f.offset <= tol)
    }

    /// The part with `normal . x <= offset` (`normal` need not be unit
    /// length), or `None` when that part has no volume. The new face on the
    /// plane is a depth face.
    pub fn clip(&self, normal: V3, offset: f64) -> Option<Polyhedron> {
        let len = norm(normal);
        if len <= 0.0 {
            return Some(self.clone());
        }
        let (n, k) = (scale(normal, 1.0 / len), offset / len);
        let eps = EPS * (1.0 + k.abs());
        let s: Vec<f64> = self.verts.iter().map(|&v| dot(n, v) - k).collect();
        if s.iter().all(|&x| x <= eps) {
            return Some(self.clone());
        }
        if s.iter().all(|&x| x >= -eps) {
            return None;
        }
        let mut verts: Vec<V3> = Vec::new();
        let mut kept: Vec<Option<usize>> = vec![None; self.verts.len()];
        for (i, &v) in self.verts.iter().enumerate() {
            if s[i] <= eps {
                kept[i] = Some(verts.len());
                verts.push(v);
            }
        }
        let mut on_plane: Vec<usize> = (0..self.verts.len())
            .filter(|&i| s[i].abs() <= eps)
            .filter_map(|i| kept[i])
            .collect();
        let mut crossing: HashMap<(usize, usize), usize> = HashMap::new();
        let mut loops = Vec::with_capacity(self.faces.len() + 1);
        for f in &self.faces {
            let mut l: Vec<usize> = Vec::with_capacity(f.verts.len() + 2);
            for (idx, &i) in f.verts.iter().enumerate() {
                let j = f.verts[(idx + 1) % f.verts.len()];
                if let Some(ki) = kept[i] {
                    l.push(ki);
                }
                let crosses = (s[i] < -eps && s[j] > eps) || (s[i] > eps && s[j] < -eps);
                if crosses {
                    let key = (i.min(j), i.max(j));
                    let nv = *crossing.entry(key).or_insert_with(|| {
                        let (a, b) = key;
                        // Computed from the canonical order, so both faces
                        // sharing the edge get the identical point.
                        let t = s[a] / (s[a] - s[b]);
                        let p = add(self.verts[a], scale(sub(self.verts[b], self.verts[a]), t));
                        verts.push(p);
                        on_plane.push(verts.len() - 1);
                        verts.len() - 1
                    });
                    l.push(nv);
                }
            }
            l.dedup();
            while l.len() > 1 && l.first() == l.last() {
                l.pop();
            }
            if l.len() >= 3 {
                loops.push((l, f.depth));
            }
        }
        on_plane.sort_unstable();
        on_plane.dedup();
        if on_plane.len() >= 3 {
            // Order the cap counter-clockwise around `n` (its outward normal).
            let c = centroid(&on_plane.iter().map(|&i| verts[i]).collect::<Vec<_>>());
            let e1 = perpendicular(n);
            let e2 = cross(n, e1);
            let mut cap: Vec<(f64, usize)> = on_plane
                .iter()
                .map(|&i| {
                    let d = sub(verts[i], c);
                    (dot(d, e2).atan2(dot(d, e1)), i)
                })
                .collect();
            cap.sort_by(|a, b| a.0.total_cmp(&b.0));
            loops.push((cap.into_iter().map(|(_, i)| i).collect(), true));
        }
        let poly = Polyhedron::from_loops(verts, loops).compacted();
        (poly.volume() > 1e-12).then_some(poly)
    }

    /// Drops vertices no face uses.
    fn compacted(self) -> Polyhedron {
        let mut map = vec![usize::MAX; self.verts.len()];
        let mut verts = Vec::new();
        let mut faces = self.faces;
        for f in &mut faces {
            for v in &mut f.verts {
                if map[*v] == usize::MAX {
                    map[*v] = verts.len();
                    verts.push(self.verts[*v]);
                }
                *v = map[*v];
            }
        }
        Polyhedron { verts, faces }
    }

    /// The edges with their two faces.
    pub fn edges(&self) -> Vec<Edge> {
        let mut directed: HashMap<(usize, usize), usize> = HashMap::new();
        for (fi, f) in self.faces.iter().enumerate() {
            for (i, &a) in f.verts.iter().enumerate() {
                directed.insert((a, f.verts[(i + 1) % f.verts.len()]), fi);
            }
        }
        let mut edges = Vec::new();
        for (fi, f) in self.faces.iter().enumerate() {
            for (i, &a) in f.verts.iter().enumerate() {
                let b = f.verts[(i + 1) % f.verts.len()];
                match directed.get(&(b, a)) {
                    // Each shared edge once: from the face walking low -> high.
                    Some(&fb) if a < b => edges.push(Edge { a, b, fa: fi, fb }),
                    Some(_) => {}
                    None => edges.push(Edge {
                        a,
                        b,
                        fa: fi,
                        fb: usize::MAX,
                    }),
                }
            }
        }
        edges
    }

    /// The part of `self` inside every face plane of `other` (their
    /// intersection), if it has volume.
    pub fn intersection(&self, other: &Polyhedron) -> Option<Polyhedron> {
        let mut p = self.clone();
        for f in &other.faces {
            p = p.clip(f.normal, f.offset)?;
        }
        Some(p)
    }
}

fn centroid(verts: &[V3]) -> V3 {
    let mut c = [0.0; 3];
    for &v in verts {
        c = add(c, v);
    }
    scale(c, 1.0 / verts.len().max(1) as f64)
}

/// Some unit vector perpendicular to the unit vector `n`.
fn perpendicular(n: V3) -> V3 {
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let p = cross(n, a);
    scale(p, 1.0 / norm(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_volume_and_clip() {
        let b = Polyhedron::cuboid([1.0, 2.0, 3.0], |v| v);
        assert!((b.volume() - 48.0).abs() < 1e-9);
        assert_eq!(b.edges().len(), 12);
        assert!(b.edges().iter().all(|e| e.fb != usize::MAX));
        let half = b.clip([0.0, 0.0, 1.0], 0.0).unwrap();
        assert!((half.volume() - 24.0).abs() < 1e-9);
        assert_eq!(half.faces.len(), 6);
        // A diagonal cut: a corner tetrahedron removed adds a face.
        let cut = b.clip([1.0, 1.0, 1.0], 5.0).unwrap();
        assert_eq!(cut.faces.len(), 7);
        assert!(cut.edges().iter().all(|e| e.fb != usize::MAX));
        let corner = 48.0 - cut.volume();
        // Corner (1,2,3) cut by x+y+z=5: legs 1,1,1 -> 1/6.
        assert!((corner - 1.0 / 6.0).abs() < 1e-9, "{corner}");
        assert!(b.clip([0.0, 0.0, 1.0], -3.0).is_none());
    }

    #[test]
    fn prism_volume_approaches_the_cylinder() {
        let p = Polyhedron::prism(1.0, 0.5, 256, |v| v);
        assert_eq!(p.faces.len(), 258);
        assert!(p.edges().iter().all(|e| e.fb != usize::MAX));
        assert!(
            (p.volume() - std::f64::consts::PI).abs() < 1e-3,
            "{}",
            p.volume()
        );
        let lower = p.clip([0.0, 0.0, 1.0], 0.0).unwrap();
        assert!((lower.volume() - std::f64::consts::PI / 2.0).abs() < 1e-3);
        assert!(lower.edges().iter().all(|e| e.fb != usize::MAX));
    }
}
