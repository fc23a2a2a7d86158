//! Evaluation of the configured disturbance w(t) of one agent.

use crate::config::Disturbance;
use crate::rng::Rng;

/// Writes w(t) (length `dim`) into `out`. The uniform model draws a fresh sample from
/// `rng` at every call (once per physics substep).
pub fn sample(d: &Disturbance, t: f64, dim: usize, rng: &mut Rng, out: &mut [f64]) {
    let out = &mut out[..dim];
    match d {
        Disturbance::None => out.iter_mut().for_each(|x| *x = 0.0),
        Disturbance::Sinusoidal { amplitude, frequency, phase, direction } => {
            let s = amplitude * (frequency * t + phase).sin();
            for (o, d) in out.iter_mut().zip(direction) {
                *o = s * d;
            }
        }
        Disturbance::Uniform { bound } => rng.in_ball(dim, *bound, out),
        Disturbance::Constant { value } => out.copy_from_slice(&value[..dim]),
    }
}
