//! The fuzz targets' short seeded run, on the stable toolchain: each body of
//! `fuzz/src/lib.rs` (included as a module, so the cargo-fuzz targets and this test run
//! the same code) over the committed seed corpus `fuzz/seeds/<target>/` and a stream of
//! inputs from the project's seeded generator. Any panic is a finding; the test lists
//! them by the promise broken, with a reproducing input in hex.
//!
//! `KNOWN` holds findings already filed, each with its reason; like a strict xfail, the
//! test also fails when a known finding no longer reproduces, so the entry is removed
//! when its fix lands. `FUZZ_REPLAY_INPUTS` scales the seeded stream (default 1).

#[path = "../fuzz/src/lib.rs"]
mod bodies;

use std::cell::Cell;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::Once;

use swarmpc::rng::Rng;

/// (target, promise, why it is known): findings whose fixes are under way elsewhere.
const KNOWN: &[(&str, &str, &str)] = &[];

thread_local! {
    static QUIET: Cell<bool> = const { Cell::new(false) };
}

/// Panics inside a body are caught and reported together; keep their default messages
/// off stderr, but only on the thread running bodies (a failing test still prints).
fn quiet_panics() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                default(info);
            }
        }));
    });
}

fn seeds(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds").join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a readable corpus entry").path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: the seed corpus is empty", dir.display());
    files.iter().map(|p| std::fs::read(p).expect("a readable seed")).collect()
}

/// `count` inputs of 0..=max_len bytes from the seeded generator.
fn stream(seed: u64, count: usize, max_len: usize) -> Vec<Vec<u8>> {
    let scale: usize = std::env::var("FUZZ_REPLAY_INPUTS").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut rng = Rng::new(seed);
    (0..count * scale)
        .map(|_| {
            let len = (rng.next_u64() % (max_len as u64 + 1)) as usize;
            (0..len).map(|_| rng.next_u64() as u8).collect()
        })
        .collect()
}

fn message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "a panic without a message".into())
}

/// The promise a panic message names (`config.roundtrip: …`), or `panic` for a panic of
/// the core itself.
fn promise(msg: &str) -> String {
    match msg.split_once(": ") {
        Some((head, _)) if head.contains('.') && !head.contains(' ') => head.to_string(),
        _ => "panic".to_string(),
    }
}

fn hex(data: &[u8]) -> String {
    data.iter().map(|b| format!("{b:02x}")).collect()
}

fn replay(target: &str, body: fn(&[u8]), inputs: Vec<Vec<u8>>) {
    quiet_panics();
    let mut found: BTreeMap<String, (usize, String, Vec<u8>)> = BTreeMap::new();
    for data in &inputs {
        QUIET.with(|q| q.set(true));
        let r = catch_unwind(AssertUnwindSafe(|| body(data)));
        QUIET.with(|q| q.set(false));
        if let Err(p) = r {
            let msg = message(p.as_ref());
            let e = found.entry(promise(&msg)).or_insert((0, msg, data.clone()));
            e.0 += 1;
        }
    }
    let known: Vec<&str> = KNOWN.iter().filter(|k| k.0 == target).map(|k| k.1).collect();
    let mut report = Vec::new();
    for (p, (count, msg, data)) in &found {
        if !known.contains(&p.as_str()) {
            let short: String = msg.chars().take(600).collect();
            report.push(format!("{p}: {count} of {} inputs, first: {short}\n    input: {}", inputs.len(), hex(data)));
        }
    }
    for k in &known {
        if !found.contains_key(*k) {
            report.push(format!("{k}: listed in KNOWN but no longer found: remove the entry"));
        }
    }
    assert!(report.is_empty(), "{target}: {} finding(s):\n{}", report.len(), report.join("\n"));
}

#[test]
fn config_parsing_and_validation_never_panic() {
    let mut inputs = seeds("config");
    inputs.extend(stream(1, 5000, 300));
    replay("config", bodies::config, inputs);
}

#[test]
fn world_steps_accept_or_refuse_actions_cleanly() {
    let mut inputs = seeds("world_step");
    inputs.extend(stream(2, 1500, 200));
    replay("world_step", bodies::world_step, inputs);
}

#[test]
fn dnmpc_steps_with_edited_controllers_stay_finite() {
    let mut inputs = seeds("dnmpc_step");
    inputs.extend(stream(3, 400, 64));
    replay("dnmpc_step", bodies::dnmpc_step, inputs);
}
