//! Obstacle sensing: rays within the detection range b_i, surface points, and a
//! least-squares sphere (or, for planar agents, circle) fit per obstacle.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, SymmetricEigen, Vector3, Vector4};
use rapier3d_f64::parry::query::{Ray, RayCast};

use super::view::ReconstructedObstacle;
use super::{v3, World};
use crate::geometry::dist;
use crate::linalg::MAX_DECOMPOSITION_ITERATIONS;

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
            let eig = SymmetricEigen::try_new(m, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
            let sol = well_conditioned_solve(&m, &v, eig.eigenvalues.as_slice())?;
            ([sol[0], sol[1], 0.0], sol[2])
        } else {
            if self.n_points < 4 {
                return None;
            }
            // bounded (nalgebra's own iteration is not): a fit that does not converge is none
            let eig = SymmetricEigen::try_new(self.ata, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)?;
            let sol = well_conditioned_solve(&self.ata, &self.atb, eig.eigenvalues.as_slice())?;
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
        let mut sum = 0.0;
        for p in &self.recent {
            let d = if self.planar {
                ((p[0] - center[0]).powi(2) + (p[1] - center[1]).powi(2)).sqrt()
            } else {
                crate::geometry::dist(*p, center)
            };
            sum += (d - radius).powi(2);
        }
        let rms = (sum / self.recent.len().max(1) as f64).sqrt();
        Some(ReconstructedObstacle { id, center, radius, n_points: self.n_points, rms_residual: rms })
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

impl World {
    /// Ray-cast obstacle sensing of every agent (once per control step). Each ray is cast
    /// on every obstacle ball within reach (the same `Ball::cast_ray` at the same collider
    /// pose that Rapier's query pipeline calls) and keeps the nearest hit before b_i.
    pub(super) fn scan(&mut self) {
        let n = self.n_agents();
        let noise = self.scenario.sensing.noise_std;
        let planar = self.model.as_dyn().planar();
        for i in 0..n {
            self.last_scan[i].clear();
            let b = self.scenario.agents[i].detection_range;
            // No obstacle surface within b_i: no ray can hit, skip casting (same result,
            // and the noise stream is only drawn on hits, so replay is unchanged).
            let p = self.positions[i];
            if !self.scenario.obstacles.iter().any(|o| dist(p, o.center) - o.radius < b) {
                continue;
            }
            // obstacles a ray of length b could reach (with room for rounding)
            self.ray_candidates.clear();
            let reach = b * (1.0 + 1e-9) + 1e-9;
            let fits = &self.fits[i];
            self.ray_candidates.extend(
                self.scenario
                    .obstacles
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| dist(p, o.center) - o.radius < reach)
                    .map(|(l, _)| (l, fits[l].n_points)),
            );
            let mut added = false;
            let origin = v3(p);
            for d in &self.directions {
                let ray = Ray::new(origin, v3(*d));
                // solid = false: an agent inside an obstacle still sees its surface.
                let mut best: Option<(usize, f64)> = None;
                for &(l, _) in &self.ray_candidates {
                    let (pose, ball) = &self.obstacle_shapes[l];
                    let max = best.map_or(b, |x| x.1);
                    if let Some(toi) = ball.cast_ray(pose, &ray, max, false) {
                        if best.is_none_or(|x| toi < x.1) {
                            best = Some((l, toi));
                        }
                    }
                }
                let Some((l, toi)) = best.filter(|x| x.1 < b) else { continue };
                let mut q = [origin.x + d[0] * toi, origin.y + d[1] * toi, origin.z + d[2] * toi];
                if noise > 0.0 {
                    let rng = &mut self.sensing_rngs[i];
                    q[0] += noise * rng.normal();
                    q[1] += noise * rng.normal();
                    if !planar {
                        q[2] += noise * rng.normal();
                    }
                }
                self.fits[i][l].add(q);
                self.last_scan[i].push(q);
                added = true;
            }
            if added {
                // refresh the fits that got points (fits are cumulative: the others keep theirs)
                for &(l, before) in &self.ray_candidates {
                    if self.fits[i][l].n_points != before {
                        self.reconstructed[i][l] = self.fits[i][l].reconstruct(l);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
