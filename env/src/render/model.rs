//! The renderer's static copy of the scene: every object's collider turned
//! into convex meshes, clipped to the ground and trimmed where it
//! interpenetrates another object, ready for per-frame projection.
//!
//! # Visibility rule (static part)
//! The ground is opaque and the camera is always above it, so the part of
//! an object below `z = 0` is never visible: every object is clipped to
//! `z >= 0` once, here. Then, for each pair of objects whose volumes
//! overlap (found by exact convex clipping), the first rule that applies:
//! 1. if the part of A on the inner side of one face plane of B lies inside
//!    B, A is cut back to the outer side of that plane (the removed part can
//!    never be seen, from anywhere);
//! 2. if the part of A between two opposite (parallel) faces of B lies
//!    inside B, A is split into the two pieces outside them (a disc pushed
//!    through a wall: one piece in front, one behind);
//! 3. the same with A and B swapped;
//! 4. otherwise the pair is left as it is, and the per-pixel depth test of
//!    the rasteriser decides, at each pixel centre, which is in front.
//!
//! In the thesis worlds (see `Renderer::visibility_decisions`): the blue,
//! magenta and light-cyan discs, which pass through the maroon wall, are
//! split around it (rule 2); the taupe panel (it sinks 5.4 mm into the
//! maroon wall and sticks 9 mm out past its right edge) and the magenta
//! disc (1.9 cm into the panel) fall under rule 4. The squares world's bars
//! cross only in the image: no two of its objects share volume.

use rapier3d::prelude::ColliderSet;

use super::polyhedron::{Polyhedron, V3};
use crate::scene::Scene;

/// Side counts of the cylinder levels of detail.
pub const LOD_SIDES: [usize; 6] = [16, 32, 64, 128, 256, 512];

/// One convex mesh in the flat f32 form the rasteriser reads.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Vertices, world coordinates.
    pub verts: Vec<[f32; 3]>,
    /// Face planes `(n, k)`: outward unit normal, `n . x = k`.
    pub planes: Vec<[f32; 4]>,
    /// Indices of the faces whose planes serve as the depth proxy.
    pub depth_faces: Vec<u32>,
    /// Edges `(a, b, fa, fb)`: face `fa` walks `a -> b`, `fb` walks `b -> a`.
    pub edges: Vec<[u32; 4]>,
    /// Face loops, concatenated (counter-clockwise seen from outside).
    pub loops: Vec<u32>,
    /// Start of each face's loop in `loops` (one more entry than faces).
    pub loop_starts: Vec<u32>,
    /// Bounding sphere centre.
    pub centre: [f32; 3],
    /// Bounding sphere radius.
    pub radius: f32,
}

impl Mesh {
    fn from_poly(p: &Polyhedron) -> Mesh {
        let verts: Vec<[f32; 3]> = p
            .verts
            .iter()
            .map(|v| [v[0] as f32, v[1] as f32, v[2] as f32])
            .collect();
        let c = p.centroid();
        let radius = p
            .verts
            .iter()
            .map(|v| super::polyhedron::norm(super::polyhedron::sub(*v, c)))
            .fold(0.0f64, f64::max);
        let mut loops = Vec::new();
        let mut loop_starts = vec![0u32];
        for f in &p.faces {
            loops.extend(f.verts.iter().map(|&v| v as u32));
            loop_starts.push(loops.len() as u32);
        }
        Mesh {
            verts,
            planes: p
                .faces
                .iter()
                .map(|f| {
                    [
                        f.normal[0] as f32,
                        f.normal[1] as f32,
                        f.normal[2] as f32,
                        f.offset as f32,
                    ]
                })
                .collect(),
            depth_faces: (0..p.faces.len() as u32)
                .filter(|&i| p.faces[i as usize].depth)
                .collect(),
            edges: p
                .edges()
                .iter()
                .map(|e| [e.a as u32, e.b as u32, e.fa as u32, e.fb as u32])
                .collect(),
            loops,
            loop_starts,
            centre: [c[0] as f32, c[1] as f32, c[2] as f32],
            // Padded for the f32 rounding of the vertices.
            radius: (radius * (1.0 + 1e-5) + 1e-4) as f32,
        }
    }
}

/// One scene object as rendered: its colour and, per level of detail, the
/// convex pieces left after clipping and trimming.
#[derive(Debug, Clone)]
pub struct ModelObject {
    /// Object index in the scene (collider `user_data`).
    pub index: usize,
    /// Flat colour, 0-255.
    pub rgb: [f32; 3],
    /// Cylinder radius (metres) for choosing the level of detail; 0 for boxes.
    pub cylinder_radius: f32,
    /// `lods[l]` are the pieces at level `l` (boxes have one level).
    pub lods: Vec<Vec<Mesh>>,
}

/// The static scene of a renderer.
#[derive(Debug, Clone)]
pub struct SceneModel {
    /// Objects that still have a visible part.
    pub objects: Vec<ModelObject>,
    /// Largest vertex count of any mesh (sizes the per-frame scratch).
    pub max_verts: usize,
    /// One line per visibility decision taken (for diagnostics and docs).
    pub decisions: Vec<String>,
}

/// A static cut applied to every level of detail of one object.
#[derive(Debug, Clone, Copy)]
enum Cut {
    /// Keep the outer side of the plane `(n, k)`.
    Trim(V3, f64),
    /// Keep the outer sides of two opposite planes (two pieces).
    Split((V3, f64), (V3, f64)),
}

fn apply(pieces: Vec<Polyhedron>, cut: Cut) -> Vec<Polyhedron> {
    let outside = |p: &Polyhedron, (n, k): (V3, f64)| p.clip([-n[0], -n[1], -n[2]], -k);
    match cut {
        Cut::Trim(n, k) => pieces.iter().filter_map(|p| outside(p, (n, k))).collect(),
        Cut::Split(f, g) => pieces
            .iter()
            .flat_map(|p| [outside(p, f), outside(p, g)])
            .flatten()
            .collect(),
    }
}

/// Containment tolerance for the trimming rules, metres.
const INSIDE_TOL: f64 = 1e-6;
/// Overlaps smaller than this (cubic metres) count as touching.
const MIN_OVERLAP: f64 = 1e-9;

fn inside(p: &Polyhedron, container: &Polyhedron) -> bool {
    p.verts.iter().all(|&v| container.contains(v, INSIDE_TOL))
}

/// Rule 1: a face of `b` whose inner side holds only parts of `a` inside `b`.
fn trim_rule(a: &Polyhedron, b: &Polyhedron) -> Option<Cut> {
    b.faces.iter().find_map(|f| {
        let inner = a.clip(f.normal, f.offset);
        match inner {
            Some(part) if !inside(&part, b) => None,
            _ => Some(Cut::Trim(f.normal, f.offset)),
        }
    })
}

/// Rule 2: two opposite faces of `b` between which `a` lies inside `b`.
fn split_rule(a: &Polyhedron, b: &Polyhedron) -> Option<Cut> {
    for (i, f) in b.faces.iter().enumerate() {
        for g in &b.faces[i + 1..] {
            if super::polyhedron::dot(f.normal, g.normal) > -1.0 + 1e-9 {
                continue;
            }
            let mid = a
                .clip(f.normal, f.offset)
                .and_then(|p| p.clip(g.normal, g.offset));
            if mid.is_none_or(|m| inside(&m, b)) {
                return Some(Cut::Split((f.normal, f.offset), (g.normal, g.offset)));
            }
        }
    }
    None
}

fn overlap(a: &[Polyhedron], b: &[Polyhedron]) -> bool {
    a.iter().any(|p| {
        b.iter()
            .any(|q| p.intersection(q).is_some_and(|x| x.volume() > MIN_OVERLAP))
    })
}

/// Base polyhedra of one collider at every level of detail (ground-clipped),
/// or `None` for a shape the renderer does not draw.
fn collider_polys(
    colliders: &ColliderSet,
    scene: &Scene,
    i: usize,
) -> Option<(f32, Vec<Polyhedron>)> {
    let co = colliders.get(scene.objects()[i].collider)?;
    let pose = *co.position();
    let to_world = move |v: V3| {
        let p = pose.transform_point(rapier3d::math::Vector::new(
            v[0] as f32,
            v[1] as f32,
            v[2] as f32,
        ));
        [p.x as f64, p.y as f64, p.z as f64]
    };
    let shape = co.shape();
    let (radius, polys) = if let Some(c) = shape.as_cuboid() {
        let h = c.half_extents;
        (
            0.0,
            vec![Polyhedron::cuboid(
                [h.x as f64, h.y as f64, h.z as f64],
                to_world,
            )],
        )
    } else if let Some(c) = shape.as_cylinder() {
        let polys = LOD_SIDES
            .iter()
            .map(|&n| Polyhedron::prism(c.radius as f64, c.half_height as f64, n, to_world))
            .collect();
        (c.radius, polys)
    } else {
        return None;
    };
    Some((radius, polys))
}

impl SceneModel {
    /// Builds the model from the scene's colliders (shapes and poses) and
    /// objects (colours).
    pub fn new(scene: &Scene) -> SceneModel {
        let colliders = &scene.physics().colliders;
        let mut decisions = Vec::new();
        // Per object: LOD polyhedra clipped to z >= 0 (keep -z <= 0).
        let mut base: Vec<Option<(f32, Vec<Polyhedron>)>> = (0..scene.objects().len())
            .map(|i| {
                let (r, polys) = collider_polys(colliders, scene, i)?;
                let clipped: Option<Vec<Polyhedron>> = polys
                    .iter()
                    .map(|p| p.clip([0.0, 0.0, -1.0], 0.0))
                    .collect();
                if clipped.is_none() {
                    decisions.push(format!(
                        "`{}` lies below the ground: never visible",
                        scene.objects()[i].name
                    ));
                }
                Some((r, clipped?))
            })
            .collect();
        let mut cuts: Vec<Vec<Cut>> = vec![Vec::new(); base.len()];
        // Representative pieces (finest level) after the cuts so far.
        let mut rep: Vec<Vec<Polyhedron>> = base
            .iter()
            .map(|b| {
                b.as_ref()
                    .map(|(_, p)| vec![p[p.len() - 1].clone()])
                    .unwrap_or_default()
            })
            .collect();
        let name = |i: usize| scene.objects()[i].name.as_str();
        for i in 0..rep.len() {
            for j in i + 1..rep.len() {
                if rep[i].is_empty() || rep[j].is_empty() || !overlap(&rep[i], &rep[j]) {
                    continue;
                }
                let single = rep[i].len() == 1 && rep[j].len() == 1;
                let rule = if single {
                    let (a, b) = (&rep[i][0], &rep[j][0]);
                    trim_rule(a, b)
                        .map(|c| (i, c, "trimmed by a face of"))
                        .or_else(|| trim_rule(b, a).map(|c| (j, c, "trimmed by a face of")))
                        .or_else(|| split_rule(a, b).map(|c| (i, c, "split around")))
                        .or_else(|| split_rule(b, a).map(|c| (j, c, "split around")))
                } else {
                    None
                };
                match rule {
                    Some((who, cut, what)) => {
                        let other = if who == i { j } else { i };
                        rep[who] = apply(std::mem::take(&mut rep[who]), cut);
                        cuts[who].push(cut);
                        decisions.push(format!(
                            "`{}` {what} `{}` ({} piece(s) left)",
                            name(who),
                            name(other),
                            rep[who].len()
                        ));
                    }
                    None => decisions.push(format!(
                        "`{}` and `{}` interpenetrate: per-pixel depth test",
                        name(i),
                        name(j)
                    )),
                }
            }
        }
        let mut objects = Vec::new();
        let mut max_verts = 0;
        for (i, b) in base.iter_mut().enumerate() {
            let Some((radius, polys)) = b.take() else {
                continue;
            };
            let lods: Vec<Vec<Mesh>> = polys
                .into_iter()
                .map(|p| {
                    let mut pieces = vec![p];
                    for &c in &cuts[i] {
                        pieces = apply(pieces, c);
                    }
                    pieces.iter().map(Mesh::from_poly).collect()
                })
                .collect();
            if lods.iter().all(|l: &Vec<Mesh>| l.is_empty()) {
                decisions.push(format!(
                    "`{}` lies inside other objects: never visible",
                    name(i)
                ));
                continue;
            }
            for m in lods.iter().flatten() {
                max_verts = max_verts.max(m.verts.len());
            }
            let rgb = scene.objects()[i].rgb;
            objects.push(ModelObject {
                index: i,
                rgb: [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32],
                cylinder_radius: radius,
                lods,
            });
        }
        SceneModel {
            objects,
            max_verts,
            decisions,
        }
    }
}
