//! The fuzz target bodies: plain functions of a byte string, run by the cargo-fuzz
//! targets (`fuzz/fuzz_targets/`) and, over the committed seed corpus and a seeded
//! stream of inputs, by the stable replay test (`tests/fuzz_replay.rs`, which includes
//! this file).
//!
//! A body returns normally when the core kept its promises for that input and panics
//! when it did not; each panic message starts with the name of the promise broken
//! (`config.roundtrip: …`), so findings can be told apart. A panic of the core itself
//! (an index out of bounds, an `expect`) is a finding too.
//!
//! - [`config`]: scenario, controller and random-range JSON (raw text, shipped text with
//!   bytes spliced in, or a shipped config with edits) → parse and validate: a typed
//!   `ConfigError` whose issues have messages (and field paths when the input is an
//!   object), or a config that round-trips through its `to_json` and checks against the
//!   shipped scenarios / controllers without panicking.
//! - [`world_step`]: a shipped scenario or a small random one, then a few `World::step`
//!   calls with actions decoded from the bytes (NaN, ±inf, subnormal, huge, raw bits,
//!   wrong lengths): `Ok` with finite states and the input projected onto ‖u‖ ≤ ū, or
//!   the matching `ActionError` with the world exactly as before.
//! - [`dnmpc_step`]: the paper controller with fuzz-edited fields on the paper scenario:
//!   a typed error, or DNMPC steps whose inputs are finite, within ū and accepted by the
//!   world.

#[path = "input.rs"]
mod input;

use std::sync::OnceLock;

use input::{action_value, mutate, Bytes};
use serde_json::Value;
use swarmpc::config::random::{random_scenario, RandomRanges};
use swarmpc::mpc::{ControllerConfig, DnmpcPolicy};
use swarmpc::world::World;
use swarmpc::{ConfigError, Scenario};

/// The shipped scenarios, by file name.
pub const SCENARIOS: &[(&str, &str)] = &[
    ("paper_unicycle", include_str!("../../configs/scenarios/paper_unicycle.json")),
    ("rigid3d_swap4", include_str!("../../configs/scenarios/rigid3d_swap4.json")),
    ("rigid3d_gravity_ring8", include_str!("../../configs/scenarios/rigid3d_gravity_ring8.json")),
];

/// The shipped controllers, by file name.
pub const CONTROLLERS: &[(&str, &str)] = &[
    ("paper_dnmpc", include_str!("../../configs/controllers/paper_dnmpc.json")),
    ("paper_dnmpc_authors_code", include_str!("../../configs/controllers/paper_dnmpc_authors_code.json")),
    ("rigid3d_dnmpc", include_str!("../../configs/controllers/rigid3d_dnmpc.json")),
    ("rigid_body_dnmpc", include_str!("../../configs/controllers/rigid_body_dnmpc.json")),
];

/// Random-scenario ranges with every key given (the generator's defaults for a unicycle).
pub const RANGES: &str = r#"{"model": "unicycle", "workspace_radius": 10.0, "agent_radius": [0.3, 0.5],
  "obstacle_radius": [0.5, 1.5], "sensing_factor": [2.0, 3.0], "input_bound": 5.0, "max_tries": 5,
  "epsilon": 0.01, "duration": 20.0}"#;

/// Candidates a fuzzed range set may try: the generator is a rejection loop, and its
/// unbounded `max_tries` is a documented knob, not something a fuzz input should turn.
const MAX_FUZZ_TRIES: u64 = 8;

/// Longest horizon (stages) a fuzzed controller is run with: a bound on the harness's
/// time per input; longer horizons are still parsed and checked by [`config`].
const MAX_FUZZ_STAGES: usize = 64;

/// Promises left unchecked while fuzzing, comma-separated in `SWARMPC_FUZZ_IGNORE`
/// (e.g. `world.projection`): a known finding would otherwise stop every run at its first
/// reproducer. The replay test sets nothing and lists known findings itself.
fn ignored(promise: &str) -> bool {
    static IGNORE: OnceLock<Vec<String>> = OnceLock::new();
    IGNORE
        .get_or_init(|| {
            std::env::var("SWARMPC_FUZZ_IGNORE")
                .map(|v| v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect())
                .unwrap_or_default()
        })
        .iter()
        .any(|p| p == promise)
}

/// A broken promise: a panic whose message starts with its name, unless ignored.
fn broken(promise: &str, detail: String) {
    if !ignored(promise) {
        panic!("{promise}: {detail}");
    }
}

/// `check!(cond, "promise", "format", args…)`: [`broken`] unless `cond` holds.
macro_rules! check {
    ($cond:expr, $promise:literal, $($fmt:tt)+) => {
        if !$cond {
            broken($promise, format!($($fmt)+));
        }
    };
}

fn shipped_scenarios() -> &'static [Scenario] {
    static S: OnceLock<Vec<Scenario>> = OnceLock::new();
    S.get_or_init(|| {
        SCENARIOS.iter().map(|(n, t)| Scenario::from_json_str(t).unwrap_or_else(|e| panic!("{n}: {e}"))).collect()
    })
}

fn shipped_controllers() -> &'static [ControllerConfig] {
    static C: OnceLock<Vec<ControllerConfig>> = OnceLock::new();
    C.get_or_init(|| {
        CONTROLLERS
            .iter()
            .map(|(n, t)| ControllerConfig::from_json_str(t).unwrap_or_else(|e| panic!("{n}: {e}")))
            .collect()
    })
}

/// A rejected config must say why: at least one issue, each with a message, and (when
/// the input was a JSON object, so every problem lies at some key) a field path.
fn check_config_error(e: &ConfigError, what: &str, object: bool) {
    let text = e.to_string();
    check!(!text.is_empty(), "config.error-shape", "{what}: empty error text");
    match e {
        ConfigError::Invalid(issues) => {
            check!(!issues.is_empty(), "config.error-shape", "{what}: Invalid with no issues");
            for i in issues {
                check!(!i.message.is_empty(), "config.error-shape", "{what}: issue at `{}` has no message", i.path);
                if object {
                    check!(
                        !i.path.is_empty(),
                        "config.error-path",
                        "{what}: an issue without a field path: {}",
                        i.message
                    );
                }
            }
        }
        ConfigError::Syntax { .. } => {}
        ConfigError::Io { .. } => broken("config.error-shape", format!("{what}: an I/O error from text: {text}")),
    }
}

fn check_scenario_text(text: &str, object: bool) {
    match Scenario::from_json_str(text) {
        Ok(s) => {
            // documented: `to_json` writes the schema the parser reads (round-trips)
            match Scenario::from_value(&s.to_json()) {
                Ok(again) => {
                    check!(again.n_agents() == s.n_agents(), "config.roundtrip", "agents differ");
                    check!(again.neighbours == s.neighbours, "config.roundtrip", "neighbours differ");
                }
                Err(e) => broken("config.roundtrip", format!("a validated scenario's to_json is rejected: {e}")),
            }
            for c in shipped_controllers() {
                if let Err(e) = c.check_against(&s) {
                    check_config_error(&e, "shipped controller against a fuzzed scenario", false);
                }
            }
        }
        Err(e) => check_config_error(&e, "scenario", object),
    }
}

fn check_controller_text(text: &str, object: bool) {
    match ControllerConfig::from_json_str(text) {
        Ok(c) => {
            match ControllerConfig::from_value(&c.to_json()) {
                Ok(again) => check!(again.to_json() == c.to_json(), "config.roundtrip", "controller JSON differs"),
                Err(e) => broken("config.roundtrip", format!("a validated controller's to_json is rejected: {e}")),
            }
            for s in shipped_scenarios() {
                if let Err(e) = c.check_against(s) {
                    check_config_error(&e, "fuzzed controller against a shipped scenario", false);
                }
            }
        }
        Err(e) => check_config_error(&e, "controller", object),
    }
}

fn check_ranges_text(text: &str, object: bool, b: &mut Bytes) {
    match RandomRanges::from_json_str(text) {
        Ok(mut r) => {
            r.max_tries = r.max_tries.min(MAX_FUZZ_TRIES);
            let (n, m) = (b.below(5), b.below(4));
            match random_scenario(n, m, b.u64(), &r) {
                Ok(s) => {
                    check!(s.n_agents() == n, "config.random", "wrong agent count");
                    if let Err(e) = Scenario::from_value(&s.to_json()) {
                        broken("config.random", format!("a generated scenario does not validate: {e}"));
                    }
                }
                Err(e) => check_config_error(&e, "random_scenario", false),
            }
        }
        Err(e) => check_config_error(&e, "ranges", object),
    }
}

/// The shipped text an edit or a splice starts from.
fn base_text(mode: u8, b: &mut Bytes) -> &'static str {
    match (mode >> 2) % 3 {
        0 => SCENARIOS[b.below(SCENARIOS.len())].1,
        1 => CONTROLLERS[b.below(CONTROLLERS.len())].1,
        _ => RANGES,
    }
}

/// Config parsing and validation on arbitrary bytes (see the module doc).
pub fn config(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mode = b.u8();
    let text = match mode % 4 {
        0 => String::from_utf8_lossy(b.rest()).into_owned(),
        1 => {
            let base = base_text(mode, &mut b);
            // shipped text with raw bytes spliced in (numbers no JSON value can hold,
            // duplicate keys, broken escapes)
            let at = b.below(base.len() + 1);
            let cut = at + b.below(4).min(base.len() - at);
            let (head, tail) = (base.get(..at), base.get(cut..));
            let splice = String::from_utf8_lossy(b.rest()).into_owned();
            match (head, tail) {
                (Some(h), Some(t)) => format!("{h}{splice}{t}"),
                _ => format!("{base}{splice}"),
            }
        }
        _ => {
            let mut v: Value = serde_json::from_str(base_text(mode, &mut b)).expect("shipped JSON parses");
            mutate(&mut v, &mut b, false, 8);
            v.to_string()
        }
    };
    let object = matches!(serde_json::from_str::<Value>(&text), Ok(Value::Object(_)));
    check_scenario_text(&text, object);
    check_controller_text(&text, object);
    check_ranges_text(&text, object, &mut b);
}

/// The world's state as text with every float's exact value (NaN included), for
/// before/after comparisons.
fn snapshot(w: &World) -> String {
    let sensed: Vec<_> = (0..w.n_agents()).map(|i| w.sensed_points(i).to_vec()).collect();
    format!(
        "{:?}|{:?}|{}|{:?}|{:?}|{:?}|{:?}",
        w.states(),
        w.time(),
        w.step_count(),
        w.positions(),
        sensed,
        w.contacts(),
        w.episode_metrics()
    )
}

/// ‖u‖ without overflow or underflow.
fn scaled_norm(u: &[f64]) -> f64 {
    let big = u.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return big;
    }
    big * u.iter().map(|x| (x / big) * (x / big)).sum::<f64>().sqrt()
}

fn world_scenario(b: &mut Bytes) -> Option<Scenario> {
    let pick = b.below(SCENARIOS.len() + 2);
    if pick < SCENARIOS.len() {
        return Some(shipped_scenarios()[pick].clone());
    }
    let mut r = RandomRanges::from_json_str(RANGES).expect("the fuzz ranges are valid");
    if b.bool() {
        r.model = "rigid_body".into();
    }
    r.input_bound = [5.0, 10.0, 1e-300, 1e6, 1e154, 1e300][b.below(6)];
    random_scenario(2 + b.below(4), b.below(4), b.u64(), &r).ok()
}

/// `World::step` with fuzzed actions (see the module doc).
pub fn world_step(data: &[u8]) {
    let mut b = Bytes::new(data);
    let Some(scenario) = world_scenario(&mut b) else { return };
    let mut world = World::new(scenario);
    let seed = b.u64();
    world.reset(if seed % 4 == 0 { None } else { Some(seed) });
    let (n, m) = (world.n_agents(), world.n_input());
    for _ in 0..1 + b.below(4) {
        let len = match b.u8() {
            0..=239 => n * m,
            x => (n * m + x as usize % 5).saturating_sub(2),
        };
        let actions: Vec<f64> = (0..len).map(|_| action_value(&mut b)).collect();
        let before = snapshot(&world);
        match world.step(&actions) {
            Ok(report) => {
                check!(len == n * m, "world.accepted-shape", "{len} values accepted for {n}×{m}");
                check!(
                    actions.iter().all(|x| x.is_finite()),
                    "world.accepted-non-finite",
                    "a non-finite action was applied: {actions:?}"
                );
                let states = world.states();
                check!(
                    states.iter().all(|x| x.is_finite()),
                    "world.non-finite-state",
                    "finite actions {actions:?} gave states {states:?}"
                );
                for i in 0..n {
                    let (u, a) = (&actions[i * m..(i + 1) * m], &report.applied[i * m..(i + 1) * m]);
                    let bound = world.scenario().agents[i].input_bound;
                    let norm = scaled_norm(u);
                    // the core's own ‖u‖ may differ from this one in the last bits
                    if norm > bound * (1.0 + 1e-12) {
                        let got = scaled_norm(a);
                        let same_direction = u.iter().zip(a).all(|(x, y)| x.signum() == y.signum() || *y == 0.0);
                        check!(
                            report.saturated[i] && (got - bound).abs() <= 1e-9 * bound && same_direction,
                            "world.projection",
                            "agent {i}: {u:?} (‖u‖ = {norm:e} > ū = {bound}) applied as {a:?}"
                        );
                    } else if norm < bound * (1.0 - 1e-12) {
                        check!(
                            !report.saturated[i] && u.iter().zip(a).all(|(x, y)| x.to_bits() == y.to_bits()),
                            "world.projection",
                            "agent {i}: {u:?} within ū = {bound} applied as {a:?}"
                        );
                    }
                }
            }
            Err(e) => {
                let after = snapshot(&world);
                check!(before == after, "world.changed-on-error", "`{e}` changed the world");
                let shape_ok = len == n * m;
                let finite = actions.iter().all(|x| x.is_finite());
                check!(!(shape_ok && finite), "world.refused-valid", "{actions:?} refused: {e}");
                let text = e.to_string();
                check!(!text.is_empty(), "world.error-text", "empty");
            }
        }
    }
}

/// One or two DNMPC steps with a fuzz-edited paper controller (see the module doc).
pub fn dnmpc_step(data: &[u8]) {
    let mut b = Bytes::new(data);
    let base = CONTROLLERS[b.below(2)].1; // the paper controller and the authors' variant
    let mut v: Value = serde_json::from_str(base).expect("shipped JSON parses");
    mutate(&mut v, &mut b, true, 3);
    let cfg = match ControllerConfig::from_value(&v) {
        Ok(c) => c,
        Err(e) => return check_config_error(&e, "fuzzed controller", true),
    };
    let scenario = &shipped_scenarios()[0];
    let horizon = match cfg.check_against(scenario) {
        Ok(h) => h,
        Err(e) => return check_config_error(&e, "fuzzed controller against the paper scenario", false),
    };
    if horizon.steps > MAX_FUZZ_STAGES {
        return;
    }
    let Ok(mut policy) = DnmpcPolicy::new(scenario, &cfg) else { return };
    let mut world = World::new(scenario.clone());
    let seed = b.u64();
    world.reset(Some(seed));
    policy.reset(Some(seed));
    let (n, m) = (world.n_agents(), world.n_input());
    for _ in 0..1 + b.below(2) {
        let views: Vec<_> = (0..n).map(|i| world.local_view(i)).collect();
        let Ok((u, _diag)) = policy.act(&views) else { return };
        check!(u.len() == n * m, "dnmpc.input-shape", "{} inputs for {n}×{m}", u.len());
        check!(u.iter().all(|x| x.is_finite()), "dnmpc.non-finite-input", "{u:?}");
        for i in 0..n {
            let bound = scenario.agents[i].input_bound;
            let norm = scaled_norm(&u[i * m..(i + 1) * m]);
            check!(norm <= bound * (1.0 + 1e-9), "dnmpc.input-bound", "agent {i}: ‖u‖ = {norm} > ū = {bound}");
        }
        if let Err(e) = world.step(&u) {
            broken("dnmpc.world-refused", format!("the world refused the DNMPC's input {u:?}: {e}"));
        }
    }
}
