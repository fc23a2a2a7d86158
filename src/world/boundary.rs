//! The workspace boundary as a solid Rapier collider.
//!
//! A triangle-mesh shell has no interior: a body pushed hard enough passes through it
//! between two substeps. Here the boundary is a compound of thick convex tiles: each tile
//! is the convex hull of one icosphere triangle on the sphere r_W and the same triangle
//! pushed out to r_W + thickness. A body that penetrates a tile is pushed back along the
//! tile's inner face, never outwards, unless it crosses the whole thickness in one
//! substep. The tiles' inner faces are inscribed in the sphere (their vertices lie on
//! it) and pulled in by [`SKIN`], so the physical wall never lies outside the exact
//! boundary; it lies inside it by at most SKIN plus the sagitta r_W (1 − cos α) reported
//! by [`BoundaryShape::sagitta`].

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use rapier3d_f64::prelude::*;

/// Inward offset [m] of the tiles' vertices from the exact sphere: covers the solver's
/// allowed penetration so that a body pressed against the wall stays inside r_W.
pub const SKIN: f64 = 0.002;

/// Icosphere subdivision level: 20 · 4^level tiles.
pub const SUBDIVISIONS: u32 = 4;

#[derive(Clone)]
pub struct BoundaryShape {
    pub shape: SharedShape,
    pub sagitta: f64,
    pub tiles: usize,
}

fn icosphere(level: u32) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    for p in v.iter_mut() {
        let n = crate::geometry::norm(*p);
        *p = crate::geometry::scale(*p, 1.0 / n);
    }
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut next = Vec::with_capacity(f.len() * 4);
        let mut midpoint = |a: usize, b: usize, v: &mut Vec<[f64; 3]>| -> usize {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                let m = crate::geometry::scale(crate::geometry::add(v[a], v[b]), 0.5);
                let n = crate::geometry::norm(m);
                v.push(crate::geometry::scale(m, 1.0 / n));
                v.len() - 1
            })
        };
        for &[a, b, c] in &f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    (v, f)
}

impl BoundaryShape {
    /// The tiles for (`radius`, `thickness`), built once per process and shared (the
    /// shape is reference-counted), so that many worlds of one scenario — a batch of
    /// environments — hold one copy.
    pub fn shared(radius: f64, thickness: f64) -> Self {
        static CACHE: OnceLock<Mutex<HashMap<(u64, u64), BoundaryShape>>> = OnceLock::new();
        let key = (radius.to_bits(), thickness.to_bits());
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        if let Ok(map) = cache.lock() {
            if let Some(b) = map.get(&key) {
                return b.clone();
            }
        }
        let b = BoundaryShape::new(radius, thickness);
        if let Ok(mut map) = cache.lock() {
            // a small cache: scenarios with many distinct radii (random ones) evict all
            if map.len() >= 64 {
                map.clear();
            }
            map.insert(key, b.clone());
        }
        b
    }

    /// Tiles for a workspace of radius `radius` centred at the collider's origin.
    pub fn new(radius: f64, thickness: f64) -> Self {
        let (v, f) = icosphere(SUBDIVISIONS);
        let mut parts = Vec::with_capacity(f.len());
        let mut min_face_distance = f64::INFINITY;
        for tri in &f {
            let mut pts = Vec::with_capacity(6);
            for &k in tri {
                let d = v[k];
                pts.push(Vector::new(d[0] * radius, d[1] * radius, d[2] * radius));
                let ro = radius + thickness;
                pts.push(Vector::new(d[0] * ro, d[1] * ro, d[2] * ro));
            }
            // Distance of the inner face's plane from the centre: the deepest point of the
            // physical wall inside the exact sphere.
            let a = crate::geometry::scale(v[tri[0]], radius);
            let b = crate::geometry::scale(v[tri[1]], radius);
            let c = crate::geometry::scale(v[tri[2]], radius);
            let n = cross(crate::geometry::sub(b, a), crate::geometry::sub(c, a));
            let nn = crate::geometry::norm(n);
            let dplane = (crate::geometry::dot(n, a) / nn).abs();
            min_face_distance = min_face_distance.min(dplane);
            if let Some(tile) = prism_tile(&pts).or_else(|| SharedShape::convex_hull(&pts)) {
                parts.push((Pose::IDENTITY, tile));
            }
        }
        let tiles = parts.len();
        BoundaryShape { shape: SharedShape::compound(parts), sagitta: radius - min_face_distance, tiles }
    }
}

/// The convex polyhedron of one tile from its known faces (`pts`: inner and outer
/// vertex of each triangle corner, interleaved): the inner and the outer triangle and
/// the three side quads (two triangles each), every triangle wound to face away from the
/// tile's centroid. The same solid as the convex hull of the six points, built without
/// the general hull algorithm (which made the boundary a tenth of a paper closed loop's
/// time, once per process).
fn prism_tile(pts: &[Vector]) -> Option<SharedShape> {
    if pts.len() != 6 {
        return None;
    }
    let i = |k: usize| 2 * k as u32;
    let o = |k: usize| 2 * k as u32 + 1;
    let mut tris = vec![[i(0), i(1), i(2)], [o(0), o(1), o(2)]];
    for k in 0..3 {
        let l = (k + 1) % 3;
        tris.push([i(k), i(l), o(l)]);
        tris.push([i(k), o(l), o(k)]);
    }
    let centroid = pts.iter().fold(Vector::ZERO, |acc, p| acc + *p) / 6.0;
    for t in &mut tris {
        let (a, b, c) = (pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]);
        if (b - a).cross(c - a).dot(a - centroid) < 0.0 {
            t.swap(1, 2);
        }
    }
    SharedShape::convex_mesh(pts.to_vec(), &tris)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    crate::dynamics::rigid_body::cross(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_6;

    #[test]
    fn icosphere_is_closed_and_tiles_are_built() {
        let (v, f) = icosphere(2);
        assert_eq!(f.len(), 320);
        // Euler characteristic of a closed genus-0 mesh: V − E + F = 2.
        let e = f.len() * 3 / 2;
        assert_eq!(v.len() as i64 - e as i64 + f.len() as i64, 2);
        let b = BoundaryShape::new(10.0, 5.0);
        assert_eq!(b.tiles, 20 * 4usize.pow(SUBDIVISIONS));
        assert!(b.sagitta > 0.0 && b.sagitta < 0.01 * 10.0, "sagitta {}", b.sagitta);
    }

    #[test]
    fn prism_tiles_are_the_convex_hulls_of_their_corners() {
        // Same solid: the same support point in every direction, for tiles all round.
        let (v, f) = icosphere(2);
        let (r, th) = (10.0, 5.0);
        for tri in f.iter().step_by(7) {
            let mut pts = Vec::new();
            for &k in tri {
                let d = v[k];
                pts.push(Vector::new(d[0] * r, d[1] * r, d[2] * r));
                pts.push(Vector::new(d[0] * (r + th), d[1] * (r + th), d[2] * (r + th)));
            }
            let tile = prism_tile(&pts).expect("a tile");
            let hull = SharedShape::convex_hull(&pts).expect("a hull");
            let (tile, hull) = (tile.as_convex_polyhedron().unwrap(), hull.as_convex_polyhedron().unwrap());
            assert_eq!(tile.faces().len(), hull.faces().len());
            // the same outward face normals (contacts use them, the support points do not)
            for face in tile.faces() {
                assert!(
                    hull.faces().iter().any(|h| (h.normal - face.normal).length() < 1e-9),
                    "tile normal {:?} is not a hull normal",
                    face.normal
                );
            }
            for a in 0..12 {
                for b in 0..6 {
                    let (th1, ph) = (a as f64 * FRAC_PI_6, b as f64 * FRAC_PI_6 - 1.3);
                    let d = Vector::new(ph.cos() * th1.cos(), ph.cos() * th1.sin(), ph.sin());
                    let (p, q) = (tile.local_support_point(d), hull.local_support_point(d));
                    assert!((p - q).length() < 1e-9, "{p:?} {q:?} along {d:?}");
                }
            }
        }
    }
}
