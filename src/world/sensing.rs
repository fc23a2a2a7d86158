//! Obstacle sensing: rays within the detection range b_i, surface points, and a
//! least-squares sphere (or, for planar agents, circle) fit per obstacle.
//!
//! Each agent casts against the obstacles within reach of b_i only (found through a
//! uniform grid of the obstacles in worlds with more than [`GRID_MIN_OBSTACLES`]), with
//! parry's ray–ball arithmetic inlined ([`ray_ball_toi`]): the same operations on the
//! same values, so the sensed points are those of `Ball::cast_ray` bit for bit.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, SymmetricEigen, Vector3, Vector4};

use super::view::ReconstructedObstacle;
use super::World;
use crate::config::Obstacle;
use crate::geometry::dist;
use crate::linalg::MAX_DECOMPOSITION_ITERATIONS;
use crate::safety::grid::{cell_for_reach, Grid};

/// Worlds with more obstacles than this find each agent's obstacles in reach through a
/// grid; below, a scan of the list is cheaper.
pub const GRID_MIN_OBSTACLES: usize = 16;

/// The obstacles of a world in a uniform grid, for the "within reach of b_i" query:
/// obstacles of radius at most the largest reach by centre (in cells as wide as the reach
/// plus the largest of their radii), the larger ones listed apart.
#[derive(Clone, Debug, Default)]
pub struct ObstacleIndex {
    grid: Grid,
    small: Vec<u32>,
    big: Vec<u32>,
    /// The reach the index was built for.
    reach: f64,
}

impl ObstacleIndex {
    /// The index for rays up to `reach` long (every agent's b_i with its rounding room).
    pub fn new(obstacles: &[Obstacle], reach: f64) -> ObstacleIndex {
        let (mut small, mut big) = (Vec::new(), Vec::new());
        let mut r_small: f64 = 0.0;
        for (l, o) in obstacles.iter().enumerate() {
            if o.radius <= reach {
                small.push(l as u32);
                r_small = r_small.max(o.radius);
            } else {
                big.push(l as u32)
            }
        }
        // a gridded obstacle whose surface lies within reach of p has its centre within
        // reach + r_small of p: cells that wide keep it in the adjacent ones
        let mut grid = Grid::default();
        grid.build(small.iter().map(|&l| obstacles[l as usize].center), cell_for_reach(reach + r_small));
        if !grid.usable() {
            big = (0..obstacles.len() as u32).collect();
            small.clear();
        }
        ObstacleIndex { grid, small, big, reach }
    }

    /// The reach the index answers [`ObstacleIndex::candidates`] for.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// Every obstacle whose surface may lie within `reach` (the index's) of p, in
    /// increasing order, into `out`: a superset of those with ‖p − c‖ − r < reach.
    pub fn candidates(&self, p: [f64; 3], n_obstacles: usize, out: &mut Vec<u32>) {
        out.clear();
        match self.grid.key(p).filter(|_| !self.small.is_empty()) {
            Some(key) => {
                self.grid.for_each_adjacent(key, |items| out.extend(items.iter().map(|&s| self.small[s as usize])))
            }
            None if self.small.is_empty() => {}
            None => out.extend((0..n_obstacles as u32).filter(|l| self.big.binary_search(l).is_err())),
        }
        out.extend_from_slice(&self.big);
        out.sort_unstable();
    }
}

/// The distance along a ray to a ball's surface, as parry's `Ball::cast_ray` (not solid)
/// computes it at the ball's pose (centre, identity rotation), whose local ray is the
/// origin minus the centre and the same direction: `oc` = origin − centre, `c` =
/// ‖oc‖² − r², `a` = ‖dir‖². Zeros' signs, where the rotation may flip them, do not reach
/// the result: b enters through b > 0, b² and −b ± √δ only.
#[inline]
pub fn ray_ball_toi(oc: [f64; 3], c: f64, dir: [f64; 3], a: f64, max: f64) -> Option<f64> {
    let b = oc[0] * dir[0] + oc[1] * dir[1] + oc[2] * dir[2];
    let toi = if a == 0.0 {
        if c > 0.0 {
            return None;
        }
        0.0
    } else {
        if c > 0.0 && b > 0.0 {
            return None;
        }
        let delta = b * b - a * c;
        if delta < 0.0 {
            return None;
        }
        let t = (-b - delta.sqrt()) / a;
        if t <= 0.0 {
            (-b + delta.sqrt()) / a
        } else {
            t
        }
    };
    (toi <= max).then_some(toi)
}

/// Running least-squares fit of a sphere ‖q − c‖² = r² to points q, through the
/// linear (Kåsa) form 2 c·q + k = ‖q‖² with k = r² − ‖c‖². The normal equations are
/// accumulated point by point, so the fit uses every point ever sensed in O(1) memory;
/// coordinates are taken relative to the first point for conditioning.
#[derive(Clone, Debug)]
pub struct SphereFit {
    planar: bool,
    origin: Option<[f64; 3]>,
    ata: Matrix4<f64>,
    atb: Vector4<f64>,
    pub n_points: usize,
    /// The most recent points (for rendering and the residual), at most `capacity`.
    pub recent: Vec<[f64; 3]>,
    next: usize,
    capacity: usize,
}

impl SphereFit {
    pub fn new(planar: bool, capacity: usize) -> Self {
        SphereFit {
            planar,
            origin: None,
            ata: Matrix4::zeros(),
            atb: Vector4::zeros(),
            n_points: 0,
            recent: Vec::new(),
            next: 0,
            capacity: capacity.max(1),
        }
    }

    pub fn add(&mut self, p: [f64; 3]) {
        let o = *self.origin.get_or_insert(p);
        let q = [p[0] - o[0], p[1] - o[1], if self.planar { 0.0 } else { p[2] - o[2] }];
        let a = Vector4::new(2.0 * q[0], 2.0 * q[1], 2.0 * q[2], 1.0);
        let b = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
        self.ata += a * a.transpose();
        self.atb += a * b;
        self.n_points += 1;
        if self.recent.len() < self.capacity {
            self.recent.push(p);
        } else {
            self.recent[self.next] = p;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// The fitted (centre, radius), once enough well-spread points exist
    /// (4 non-coplanar in 3D, 3 non-collinear in the plane).
    pub fn solve(&self) -> Option<([f64; 3], f64)> {
        let o = self.origin?;
        let (c, k) = if self.planar {
            if self.n_points < 3 {
                return None;
            }
            let idx = [0usize, 1, 3];
            let m = Matrix3::from_fn(|i, j| self.ata[(idx[i], idx[j])]);
            let v = Vector3::new(self.atb[0], self.atb[1], self.atb[3]);
            let sol = conditioned_solve(&m, &v, || {
                let eig = SymmetricEigen::try_new(m, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
                well_conditioned_solve(&m, &v, eig.eigenvalues.as_slice())
            })?;
            ([sol[0], sol[1], 0.0], sol[2])
        } else {
            if self.n_points < 4 {
                return None;
            }
            // bounded (nalgebra's own iteration is not): a fit that does not converge is none
            let sol = conditioned_solve(&self.ata, &self.atb, || {
                let eig = SymmetricEigen::try_new(self.ata, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
                well_conditioned_solve(&self.ata, &self.atb, eig.eigenvalues.as_slice())
            })?;
            ([sol[0], sol[1], sol[2]], sol[3])
        };
        let r2 = k + c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        if !(r2 > 0.0) {
            return None;
        }
        let center = [c[0] + o[0], c[1] + o[1], if self.planar { 0.0 } else { c[2] + o[2] }];
        Some((center, r2.sqrt()))
    }

    pub fn reconstruct(&self, id: usize) -> Option<ReconstructedObstacle> {
        let (center, radius) = self.solve()?;
        Some(self.reconstruction(id, center, radius))
    }

    /// The reconstruction for a solved (centre, radius) of this fit: the RMS residual
    /// over the kept points.
    pub fn reconstruction(&self, id: usize, center: [f64; 3], radius: f64) -> ReconstructedObstacle {
        ReconstructedObstacle {
            id,
            center,
            radius,
            n_points: self.n_points,
            rms_residual: self.rms_residual(center, radius),
        }
    }

    /// RMS distance of the kept points to the sphere (circle) (centre, radius).
    pub fn rms_residual(&self, center: [f64; 3], radius: f64) -> f64 {
        let mut sum = 0.0;
        for p in &self.recent {
            let d = if self.planar {
                ((p[0] - center[0]).powi(2) + (p[1] - center[1]).powi(2)).sqrt()
            } else {
                crate::geometry::dist(*p, center)
            };
            sum += (d - radius).powi(2);
        }
        (sum / self.recent.len().max(1) as f64).sqrt()
    }
}

/// Solve the normal equations m x = v when m is well conditioned (smallest eigenvalue at
/// least 1e-12 of the largest): degenerate point sets (coplanar, collinear) give `None`.
/// `eigenvalues` are m's (nalgebra's `symmetric_eigen`, at the matrix's static size: the
/// same algorithm as on a heap `DMatrix`, without the allocation).
fn well_conditioned_solve<const D: usize>(
    m: &SMatrix<f64, D, D>,
    v: &SVector<f64, D>,
    eigenvalues: &[f64],
) -> Option<SVector<f64, D>> {
    let max = eigenvalues.iter().cloned().fold(0.0, f64::max);
    let min = eigenvalues.iter().cloned().fold(f64::INFINITY, f64::min);
    if !(max > 0.0) || min < 1e-12 * max {
        return None;
    }
    m.cholesky().map(|c| c.solve(v))
}

/// [`well_conditioned_solve`] without the eigen-decomposition where a cheap bound decides
/// the test: with the Cholesky factor L of m, λ_min ≥ 1 / ‖L⁻¹‖_F² and λ_max ≤ tr m, so
/// a bound on λ_min / λ_max above 1e-8 (four orders above the test's 1e-12, far beyond
/// the eigenvalues' rounding of about 1e-15 λ_max) means the test passes; the solve is
/// then the same Cholesky solve. Anything else takes the eigenvalues (`eigen`), as
/// [`SphereFit::solve`] always did.
fn conditioned_solve<const D: usize>(
    m: &SMatrix<f64, D, D>,
    v: &SVector<f64, D>,
    eigen: impl FnOnce() -> Option<SVector<f64, D>>,
) -> Option<SVector<f64, D>> {
    let trace = m.trace();
    if let Some(c) = (*m).cholesky() {
        if let Some(inv) = c.l().try_inverse() {
            let bound = 1.0 / (inv.norm_squared() * trace);
            if bound.is_finite() && bound > 1e-8 {
                return Some(c.solve(v));
            }
        }
    }
    eigen()
}

/// One obstacle within an agent's reach, prepared for its rays.
#[derive(Clone, Copy, Debug)]
pub(super) struct RayTarget {
    obstacle: usize,
    /// Some ray hit it in this scan.
    hit: bool,
    /// Ray origin minus the centre, and ‖·‖² − r² (parry's `c`).
    oc: [f64; 3],
    c: f64,
}

/// What an agent knows of one obstacle its rays have hit: the running fit and its last
/// solution (centre, radius; `None` until the points define a sphere). The residual of
/// the reconstruction is computed when a view asks for it (`World::local_view_into`): it
/// reads every kept point, and the fit changes only in a scan, so it is the value a
/// computation at the scan would give.
#[derive(Clone, Debug)]
pub(super) struct Known {
    pub obstacle: usize,
    pub fit: SphereFit,
    pub solved: Option<([f64; 3], f64)>,
}

impl Known {
    /// The reconstruction as views report it.
    pub fn reconstruction(&self) -> Option<ReconstructedObstacle> {
        let (center, radius) = self.solved?;
        Some(self.fit.reconstruction(self.obstacle, center, radius))
    }
}

/// Agent i's entry for obstacle l in its list sorted by obstacle, created empty on the
/// first hit (an obstacle never hit holds nothing: memory grows with what an agent has
/// sensed, not with N × L).
fn known_entry(known: &mut Vec<Known>, l: usize, planar: bool, capacity: usize) -> &mut Known {
    let at = match known.binary_search_by_key(&l, |k| k.obstacle) {
        Ok(at) => at,
        Err(at) => {
            known.insert(at, Known { obstacle: l, fit: SphereFit::new(planar, capacity), solved: None });
            at
        }
    };
    &mut known[at]
}

impl World {
    /// Ray-cast obstacle sensing of every agent (once per control step). Each ray is cast
    /// on every obstacle ball within reach (`ray_ball_toi`: the arithmetic of the
    /// `Ball::cast_ray` that Rapier's query pipeline calls) and keeps the nearest hit
    /// before b_i.
    pub(super) fn scan(&mut self) {
        let n = self.n_agents();
        let noise = self.scenario.sensing.noise_std;
        let planar = self.model.as_dyn().planar();
        let obstacles = &self.scenario.obstacles;
        for i in 0..n {
            self.last_scan[i].clear();
            let b = self.scenario.agents[i].detection_range;
            let p = self.positions[i];
            // obstacles a ray of length b could reach (with room for rounding)
            let reach = b * (1.0 + 1e-9) + 1e-9;
            self.near_obstacles.clear();
            match &self.obstacle_index {
                Some(index) => index.candidates(p, obstacles.len(), &mut self.near_obstacles),
                None => self.near_obstacles.extend(0..obstacles.len() as u32),
            }
            // No obstacle surface within b_i: no ray can hit, skip casting (same result,
            // and the noise stream is only drawn on hits, so replay is unchanged).
            let near = &self.near_obstacles;
            if !near.iter().any(|&l| dist(p, obstacles[l as usize].center) - obstacles[l as usize].radius < b) {
                continue;
            }
            self.ray_targets.clear();
            self.ray_targets.extend(
                near.iter()
                    .map(|&l| (l as usize, &obstacles[l as usize]))
                    .filter(|(_, o)| dist(p, o.center) - o.radius < reach)
                    .map(|(l, o)| {
                        let oc = [p[0] - o.center[0], p[1] - o.center[1], p[2] - o.center[2]];
                        let c = (oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2]) - o.radius * o.radius;
                        RayTarget { obstacle: l, hit: false, oc, c }
                    }),
            );
            let (cap, known) = (self.scenario.sensing.max_points as usize, &mut self.known[i]);
            for (d, &a) in self.directions.iter().zip(&self.direction_norms) {
                // solid = false: an agent inside an obstacle still sees its surface.
                let mut best: Option<(usize, f64)> = None;
                for (k, target) in self.ray_targets.iter().enumerate() {
                    let max = best.map_or(b, |x| x.1);
                    if let Some(toi) = ray_ball_toi(target.oc, target.c, *d, a, max) {
                        if best.is_none_or(|x| toi < x.1) {
                            best = Some((k, toi));
                        }
                    }
                }
                let Some((k, toi)) = best.filter(|x| x.1 < b) else { continue };
                let mut q = [p[0] + d[0] * toi, p[1] + d[1] * toi, p[2] + d[2] * toi];
                if noise > 0.0 {
                    let rng = &mut self.sensing_rngs[i];
                    q[0] += noise * rng.normal();
                    q[1] += noise * rng.normal();
                    if !planar {
                        q[2] += noise * rng.normal();
                    }
                }
                let target = &mut self.ray_targets[k];
                target.hit = true;
                known_entry(known, target.obstacle, planar, cap).fit.add(q);
                self.last_scan[i].push(q);
            }
            // refresh the fits that got points (fits are cumulative: the others keep theirs)
            for t in self.ray_targets.iter().filter(|t| t.hit) {
                let entry = known_entry(known, t.obstacle, planar, cap);
                entry.solved = entry.fit.solve();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use rapier3d_f64::parry::query::{Ray, RayCast};
    use rapier3d_f64::parry::shape::Ball;
    use rapier3d_f64::prelude::{Pose, Rotation, Vector};

    /// The inlined ray–ball arithmetic gives parry's `Ball::cast_ray` at the collider's
    /// pose bit for bit: random rays, origins on the surface, inside, tangent rays,
    /// planar rays and a zero direction.
    #[test]
    fn ray_ball_toi_is_parrys_cast_ray_bit_for_bit() {
        let mut rng = Rng::new(21);
        let mut hits = 0;
        for k in 0..200_000 {
            let c = [rng.range(-5.0, 5.0), rng.range(-5.0, 5.0), if k % 3 == 0 { 0.0 } else { rng.range(-5.0, 5.0) }];
            let r = rng.range(0.01, 3.0);
            let mut d = [rng.normal(), rng.normal(), if k % 3 == 0 { 0.0 } else { rng.normal() }];
            let n = crate::geometry::norm(d);
            d = d.map(|x| x / n);
            let o = match k % 6 {
                // on the surface
                0 | 1 => {
                    let u = [rng.normal(), rng.normal(), if k % 3 == 0 { 0.0 } else { rng.normal() }];
                    let m = crate::geometry::norm(u);
                    [c[0] + r * u[0] / m, c[1] + r * u[1] / m, c[2] + r * u[2] / m]
                }
                // tangent: the ray passes the ball at distance r from its centre
                2 => {
                    let side = [-d[1], d[0], 0.0];
                    let s = crate::geometry::norm(side).max(1e-300);
                    let back = rng.range(0.0, 4.0);
                    [c[0] + r * side[0] / s - back * d[0], c[1] + r * side[1] / s - back * d[1], c[2] - back * d[2]]
                }
                3 => [c[0] + rng.range(-0.5, 0.5) * r, c[1], c[2]],
                _ => [rng.range(-8.0, 8.0), rng.range(-8.0, 8.0), if k % 3 == 0 { 0.0 } else { rng.range(-8.0, 8.0) }],
            };
            if k % 1000 == 999 {
                d = [0.0; 3];
            }
            let max = rng.range(0.5, 6.0);
            let pose = Pose::from_parts(Vector::new(c[0], c[1], c[2]), Rotation::IDENTITY);
            let ray = Ray::new(Vector::new(o[0], o[1], o[2]), Vector::new(d[0], d[1], d[2]));
            let want = Ball::new(r).cast_ray(&pose, &ray, max, false);
            let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
            let cc = (oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2]) - r * r;
            let a = (d[0] * d[0]) + (d[1] * d[1]) + (d[2] * d[2]);
            let got = ray_ball_toi(oc, cc, d, a, max);
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "case {k}: {o:?} {d:?} {c:?} {r}");
            hits += got.is_some() as usize;
        }
        assert!(hits > 50_000, "{hits}");
    }

    /// The cheap conditioning bound never changes a fit's outcome: on well-spread,
    /// nearly collinear, nearly coplanar and repeated points, `solve` gives the bits the
    /// eigenvalue test gives.
    #[test]
    fn the_conditioning_bound_gives_the_eigenvalue_tests_results() {
        let mut rng = Rng::new(5);
        let (mut some, mut none) = (0, 0);
        for k in 0..20_000 {
            let planar = k % 2 == 0;
            let mut fit = SphereFit::new(planar, 16);
            let flat = [1.0, 1e-3, 1e-6, 1e-9, 0.0][k % 5];
            let c = [rng.range(-5.0, 5.0), rng.range(-5.0, 5.0), rng.range(-5.0, 5.0)];
            let r = rng.range(0.05, 3.0);
            for _ in 0..(2 + k % 9) {
                let a = rng.range(0.0, 0.3 + 6.0 * flat);
                let b = rng.range(-1.0, 1.0) * flat;
                fit.add([c[0] + r * a.cos() * b.cos(), c[1] + r * a.sin() * b.cos(), c[2] + r * b.sin()]);
            }
            let reference = if planar {
                if fit.n_points < 3 {
                    None
                } else {
                    let idx = [0usize, 1, 3];
                    let m = Matrix3::from_fn(|i, j| fit.ata[(idx[i], idx[j])]);
                    let v = Vector3::new(fit.atb[0], fit.atb[1], fit.atb[3]);
                    SymmetricEigen::try_new(m, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)
                        .and_then(|e| well_conditioned_solve(&m, &v, e.eigenvalues.as_slice()))
                        .map(|s| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                }
            } else if fit.n_points < 4 {
                None
            } else {
                SymmetricEigen::try_new(fit.ata, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)
                    .and_then(|e| well_conditioned_solve(&fit.ata, &fit.atb, e.eigenvalues.as_slice()))
                    .map(|s| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            let got = if planar {
                if fit.n_points < 3 {
                    None
                } else {
                    let idx = [0usize, 1, 3];
                    let m = Matrix3::from_fn(|i, j| fit.ata[(idx[i], idx[j])]);
                    let v = Vector3::new(fit.atb[0], fit.atb[1], fit.atb[3]);
                    conditioned_solve(&m, &v, || {
                        let e = SymmetricEigen::try_new(m, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
                        well_conditioned_solve(&m, &v, e.eigenvalues.as_slice())
                    })
                    .map(|s| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                }
            } else if fit.n_points < 4 {
                None
            } else {
                conditioned_solve(&fit.ata, &fit.atb, || {
                    let e = SymmetricEigen::try_new(fit.ata, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
                    well_conditioned_solve(&fit.ata, &fit.atb, e.eigenvalues.as_slice())
                })
                .map(|s| s.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            assert_eq!(got, reference, "case {k}");
            if got.is_some() {
                some += 1
            } else {
                none += 1
            }
        }
        assert!(some > 2000 && none > 2000, "{some} {none}");
    }

    #[test]
    fn exact_points_give_exact_sphere() {
        let c = [1.0, -2.0, 0.5];
        let r = 1.3;
        let mut fit = SphereFit::new(false, 64);
        // a small cap of points seen from one side
        for k in 0..40 {
            let th = 0.2 + 0.02 * k as f64;
            let ph = 0.3 * (k as f64).sin();
            fit.add([c[0] + r * th.cos() * ph.cos(), c[1] + r * th.sin() * ph.cos(), c[2] + r * ph.sin()]);
        }
        let (cc, rr) = fit.solve().unwrap();
        assert!(crate::geometry::dist(cc, c) < 1e-8);
        assert!((rr - r).abs() < 1e-8);
    }

    #[test]
    fn planar_circle_fit_and_degenerate_inputs() {
        let mut fit = SphereFit::new(true, 8);
        fit.add([1.0, 0.0, 0.0]);
        fit.add([2.0, 0.0, 0.0]);
        assert!(fit.solve().is_none(), "two points cannot define a circle");
        let mut line = SphereFit::new(true, 8);
        for k in 0..5 {
            line.add([k as f64, 2.0 * k as f64, 0.0]);
        }
        assert!(line.solve().is_none(), "collinear points are rejected");
        let mut circ = SphereFit::new(true, 8);
        for k in 0..6 {
            let a = 0.3 * k as f64;
            circ.add([3.0 + 2.0 * a.cos(), -1.0 + 2.0 * a.sin(), 0.0]);
        }
        let (c, r) = circ.solve().unwrap();
        assert!((c[0] - 3.0).abs() < 1e-9 && (c[1] + 1.0).abs() < 1e-9 && (r - 2.0).abs() < 1e-9);
        assert!(circ.recent.len() == 6);
    }
}
