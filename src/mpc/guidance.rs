//! Goal guidance (`guidance` section, `config::Guidance`): the shortest path around the
//! obstacles an agent has reconstructed, and the point a look-ahead distance along it
//! that the agent steers for instead of its own goal (see the section's doc).
//!
//! The path is the shortest one in a visibility graph: the agent's position, its goal
//! and, around every grown obstacle B(c, R), the vertices of a polygon (planar models:
//! 8 vertices) or polyhedron (3D: 26) that contains B; an edge joins two nodes whose
//! segment misses every grown obstacle. An obstacle the agent (or its goal) is already
//! inside, grown, is shrunk to pass just inside that point, so a path that leaves it
//! still exists. Edges that pass an obstacle clockwise about z count
//! [`CLOCKWISE_BIAS`] longer (a passing convention every agent shares). The graph is
//! small (a few dozen nodes for the obstacles in reach) and built anew at every step
//! from the view alone; nothing is remembered.

use super::config::Guidance;
use super::goal_frame::GoalFrame;
use crate::config::Scenario;
use crate::world::LocalView;

/// The relative extra length of a path edge that passes an obstacle clockwise (about
/// z): where the two ways around differ by less than this, every agent takes the
/// counter-clockwise one, so neighbours on either side of the straight line, or pushed
/// apart by each other, do not split around the obstacle and break their range. At
/// 0.05 a pair in line behind an obstacle still split (the rear one, pushed aside by
/// the front one, found its own side 10 % shorter).
pub const CLOCKWISE_BIAS: f64 = 0.3;

/// Points tried along the path, from the look-ahead distance back to the start, for the
/// farthest one in clear sight.
const LOOKAHEAD_SAMPLES: usize = 16;

/// Polygon vertices per grown obstacle, planar models.
const PLANAR_VERTICES: usize = 8;

/// The visibility-graph guidance of one run.
#[derive(Clone, Debug)]
pub struct Guide {
    clearance: f64,
    lookahead: f64,
    frame: GoalFrame,
    /// Unit directions of the vertices around a grown obstacle and the factor on R
    /// that puts the polygon's (polyhedron's) edges outside the ball.
    directions: Vec<[f64; 3]>,
    scale: f64,
}

/// A grown obstacle: centre and radius.
pub(crate) type Ball = ([f64; 3], f64);

impl Guide {
    /// The guide of `cfg` on `scenario`, `None` when guidance is off.
    pub fn new(cfg: &Guidance, scenario: &Scenario) -> Option<Guide> {
        let Guidance::Visibility { clearance, lookahead } = *cfg else { return None };
        let m = scenario.agents[0].dynamics.as_dyn();
        let planar = m.planar();
        let (directions, scale) = if planar {
            let step = std::f64::consts::TAU / PLANAR_VERTICES as f64;
            let d = (0..PLANAR_VERTICES).map(|k| [(k as f64 * step).cos(), (k as f64 * step).sin(), 0.0]).collect();
            // the polygon's edge midpoints lie at R cos(π/n): push them out past R
            (d, 1.02 / (step / 2.0).cos())
        } else {
            let mut d = Vec::with_capacity(26);
            for x in -1i32..=1 {
                for y in -1i32..=1 {
                    for z in -1i32..=1 {
                        if (x, y, z) != (0, 0, 0) {
                            let v = [x as f64, y as f64, z as f64];
                            let n = crate::geometry::norm(v);
                            d.push([v[0] / n, v[1] / n, v[2] / n]);
                        }
                    }
                }
            }
            // neighbouring directions are at most 54.7° apart (axis to diagonal): their
            // chords' midpoints lie at R cos(27.4°) at least
            (d, 1.02 / (0.5 * (1.0f64 / 3.0f64.sqrt()).acos()).cos())
        };
        Some(Guide { clearance, lookahead, frame: GoalFrame::new(scenario), directions, scale })
    }

    /// Agent `view.agent`'s view with its goal moved onto the guidance path, or `None`
    /// when the straight line to its goal is clear (or no path exists).
    pub fn view_for(&self, view: &LocalView) -> Option<LocalView> {
        let (target, heading) = self.target(view)?;
        Some(self.frame.with_goal(view, target, heading))
    }

    /// The farthest point of the shortest path within `lookahead` along it that lies
    /// in clear sight of the agent, and the path's heading there.
    pub fn target(&self, view: &LocalView) -> Option<([f64; 3], f64)> {
        use crate::geometry::{norm, sub};
        let p = self.frame.position(&view.state);
        let g = self.frame.position(&view.goal);
        let planar = self.frame.position_indices.len() < 3;
        let balls: Vec<Ball> = view
            .obstacles
            .iter()
            .filter_map(|o| grown_ball(o.center, o.radius, [view.radius, self.clearance], planar, p, g))
            .collect();
        if balls.is_empty() || clear(p, g, &balls) {
            return None;
        }
        let ws = &view.workspace;
        let (nodes, path, length) = self.shortest_path(p, g, &balls, ws.center, ws.radius - view.radius)?;
        // the point at arc length `at` along the path and its segment's heading
        let point = |at: f64| {
            let mut left = at;
            for w in path.windows(2) {
                let (a, b) = (nodes[w[0]], nodes[w[1]]);
                let ab = sub(b, a);
                let len = norm(ab);
                if len >= left && len > 0.0 {
                    let f = left / len;
                    return ([a[0] + ab[0] * f, a[1] + ab[1] * f, a[2] + ab[2] * f], ab[1].atan2(ab[0]));
                }
                left -= len;
            }
            let ab = sub(g, nodes[path[path.len() - 2]]);
            (g, ab[1].atan2(ab[0]))
        };
        // the farthest point within `lookahead` along the path that the agent sees
        // along a clear line (every point of the first edge does): steering for a
        // point past a corner would cut it into the obstacle
        let first = norm(sub(nodes[path[1]], p));
        let reach = self.lookahead.min(length);
        (0..=LOOKAHEAD_SAMPLES).find_map(|k| {
            let at = reach * (1.0 - k as f64 / LOOKAHEAD_SAMPLES as f64);
            let (q, heading) = point(at);
            (at <= first || clear(p, q, &balls)).then_some((q, heading))
        })
    }

    /// The shortest path from `p` to `g` around `balls` (grown obstacles) with its
    /// vertices inside the ball of radius `room` about `center`: the graph's nodes, the
    /// path as node indices from p (0) to g (1), and its length (with the clockwise
    /// bias); `None` when no path exists.
    pub(crate) fn shortest_path(
        &self,
        p: [f64; 3],
        g: [f64; 3],
        balls: &[Ball],
        center: [f64; 3],
        room: f64,
    ) -> Option<(Vec<[f64; 3]>, Vec<usize>, f64)> {
        use crate::geometry::{norm, sub};
        let mut nodes = vec![p, g];
        for &(c, r) in balls {
            for d in &self.directions {
                let q = [c[0] + d[0] * r * self.scale, c[1] + d[1] * r * self.scale, c[2] + d[2] * r * self.scale];
                if norm(sub(q, center)) <= room && balls.iter().all(|&(c2, r2)| norm(sub(q, c2)) > r2) {
                    nodes.push(q);
                }
            }
        }
        // Dijkstra over the complete visibility graph (a few dozen nodes): O(n²) edges
        let n = nodes.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut done = vec![false; n];
        dist[0] = 0.0;
        let nearest = |dist: &[f64], done: &[bool]| {
            (0..n).filter(|&k| !done[k] && dist[k].is_finite()).min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        };
        while let Some(u) = nearest(&dist, &done) {
            if u == 1 {
                break;
            }
            done[u] = true;
            for v in 0..n {
                if done[v] {
                    continue;
                }
                let d = dist[u] + self.edge_cost(nodes[u], nodes[v], balls);
                if d < dist[v] && clear(nodes[u], nodes[v], balls) {
                    dist[v] = d;
                    prev[v] = u;
                }
            }
        }
        if !dist[1].is_finite() {
            return None;
        }
        let mut path = vec![1];
        while path[path.len() - 1] != 0 {
            path.push(prev[path[path.len() - 1]]);
        }
        path.reverse();
        Some((nodes, path, dist[1]))
    }
}

impl Guide {
    /// The length of edge a→b, longer by the factor 1 + [`CLOCKWISE_BIAS`] where it
    /// passes a grown ball (within 5 % of the polygon's radius) with the ball on its
    /// right, i.e. turning clockwise about z around it.
    fn edge_cost(&self, a: [f64; 3], b: [f64; 3], balls: &[Ball]) -> f64 {
        use crate::geometry::{dot, norm, sub};
        let ab = sub(b, a);
        let len = norm(ab);
        if len == 0.0 {
            return 0.0;
        }
        let clockwise = balls.iter().any(|&(c, r)| {
            let ac = sub(c, a);
            let t = (dot(ac, ab) / (len * len)).clamp(0.0, 1.0);
            let q = [a[0] + ab[0] * t - c[0], a[1] + ab[1] * t - c[1], a[2] + ab[2] * t - c[2]];
            dot(q, q) <= (r * self.scale * 1.05).powi(2) && ab[0] * ac[1] - ab[1] * ac[0] < 0.0
        });
        if clockwise {
            len * (1.0 + CLOCKWISE_BIAS)
        } else {
            len
        }
    }
}

/// Obstacle B(`center`, `radius`) grown by the sum of `grow` for a path from `p` to `g`:
/// for planar models its cross-section in the plane of `p` (`None` where it misses that
/// plane), and where the grown ball holds `p` or `g`, shrunk to pass just inside them, so
/// that a path out of it still exists (`None` where nothing is left).
pub(crate) fn grown_ball(
    center: [f64; 3],
    radius: f64,
    grow: [f64; 2],
    planar: bool,
    p: [f64; 3],
    g: [f64; 3],
) -> Option<Ball> {
    use crate::geometry::{norm, sub};
    let (mut c, mut r) = (center, radius);
    if planar {
        let dz = c[2] - p[2];
        if dz.abs() >= r {
            return None;
        }
        r = (r * r - dz * dz).sqrt();
        c[2] = p[2];
    }
    let mut big = r + grow[0] + grow[1];
    for q in [p, g] {
        big = big.min(norm(sub(q, c)) * (1.0 - 1e-9));
    }
    (big > 0.0).then_some((c, big))
}

/// Whether segment a→b misses every ball.
pub(crate) fn clear(a: [f64; 3], b: [f64; 3], balls: &[Ball]) -> bool {
    use crate::geometry::{dot, sub};
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    balls.iter().all(|&(c, r)| {
        let ac = sub(c, a);
        let t = if len2 > 0.0 { (dot(ac, ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let q = [a[0] + ab[0] * t - c[0], a[1] + ab[1] * t - c[1], a[2] + ab[2] * t - c[2]];
        dot(q, q) > r * r
    })
}
