//! Small exact-geometry helpers on `[f64; 3]` (the core's math at the Rapier boundary
//! converts to and from these). [`norm`] and [`dist`] neither overflow nor underflow.

#[inline]
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// ‖a‖₂: sqrt(a·a) bit for bit where a·a is a normal finite number, else computed on
/// a scaled by max |a_k| (the slice version is `linalg::norm`). NaN in gives NaN.
#[inline]
pub fn norm(a: [f64; 3]) -> f64 {
    let s = dot(a, a);
    if s.is_finite() && s >= f64::MIN_POSITIVE {
        s.sqrt()
    } else {
        scaled_norm(a)
    }
}

#[cold]
fn scaled_norm(a: [f64; 3]) -> f64 {
    let amax = a[0].abs().max(a[1].abs()).max(a[2].abs());
    if a.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    if amax == 0.0 || !amax.is_finite() {
        return amax;
    }
    amax * norm_plain(scale(a, 1.0 / amax))
}

#[inline]
fn norm_plain(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

/// `n` unit directions spread over the sphere (Fibonacci lattice), deterministic.
pub fn fibonacci_directions(n: usize) -> Vec<[f64; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let y = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let phi = golden * k as f64;
            [r * phi.cos(), y, r * phi.sin()]
        })
        .collect()
}

/// `n` unit directions evenly spaced on the circle in the x–y plane.
pub fn ring_directions(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            [a.cos(), a.sin(), 0.0]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norm_is_overflow_safe_and_plain_for_ordinary_vectors() {
        assert_eq!(norm([1.0, 2.0, 2.0]), 3.0);
        assert_eq!(norm([0.3, -1.7, 2.9]).to_bits(), dot([0.3, -1.7, 2.9], [0.3, -1.7, 2.9]).sqrt().to_bits());
        let n = norm([1e300, 1e300, 0.0]);
        assert!((n / (1e300 * std::f64::consts::SQRT_2) - 1.0).abs() < 1e-15, "{n}");
        assert!((dist([-1e300, 0.0, 0.0], [1e300, 0.0, 0.0]) / 2e300 - 1.0).abs() < 1e-15);
        assert!((norm([3e-200, 4e-200, 0.0]) / 5e-200 - 1.0).abs() < 1e-15);
        assert_eq!(norm([0.0; 3]), 0.0);
        assert!(norm([f64::NAN, 0.0, 0.0]).is_nan());
    }
}
