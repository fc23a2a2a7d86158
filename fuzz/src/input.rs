//! How the fuzz bodies read their byte string: a cursor that never fails (an exhausted
//! input reads as zeros), the value palettes (extremes, non-finite numbers, subnormals,
//! counts at the integer limits) and the JSON mutation engine that turns bytes into
//! edits of a shipped config.

use serde_json::{Map, Number, Value};

/// A cursor over the fuzz input. Reads past the end give zeros, so every byte string is
/// a complete program and libFuzzer's shrinking keeps working.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data, pos: 0 }
    }

    pub fn is_empty(&self) -> bool {
        self.pos >= self.data.len()
    }

    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    pub fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        b.iter_mut().for_each(|x| *x = self.u8());
        u64::from_le_bytes(b)
    }

    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// Uniform-ish in `0..n` (n ≥ 1).
    pub fn below(&mut self, n: usize) -> usize {
        self.u16() as usize % n.max(1)
    }

    /// The bytes not read yet.
    pub fn rest(&mut self) -> &'a [u8] {
        let r = self.data.get(self.pos..).unwrap_or(&[]);
        self.pos = self.data.len();
        r
    }
}

/// Numbers at the edges of what a config or an action can hold.
pub const EXTREMES: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.5,
    0.1,
    3.0,
    100.0,
    1e-9,
    5e-324,
    f64::MIN_POSITIVE,
    1e-300,
    1e6,
    1e9,
    1e15,
    1.3e154,
    1e200,
    1e300,
    1e308,
    f64::MAX,
    -f64::MAX,
    -1e300,
    4294967295.0,
    4294967296.0,
    9007199254740993.0,
    1.8446744073709552e19,
];

/// One action component: non-finite values, signed zeros, subnormals, overflow-prone
/// magnitudes, raw bit patterns and (most often) moderate values.
pub fn action_value(b: &mut Bytes) -> f64 {
    let sign = if b.bool() { -1.0 } else { 1.0 };
    match b.u8() % 32 {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 0.0,
        4 => -0.0,
        5 => sign * 5e-324,
        6 => sign * f64::MIN_POSITIVE,
        7 => sign * 1.4e154,
        8 => sign * 1e300,
        9 => sign * f64::MAX,
        10 | 11 => f64::from_bits(b.u64()),
        12 => sign * EXTREMES[b.below(EXTREMES.len())],
        _ => (b.u16() as f64 / 65535.0 * 2.0 - 1.0) * 30.0,
    }
}

const STRINGS: &[&str] = &[
    "",
    "x",
    "unicycle",
    "rigid_body",
    "sequential",
    "concurrent",
    "paper",
    "soft",
    "hard",
    "none",
    "clarabel",
    "riccati",
    "sinusoid",
    "gaussian",
    "uniform",
    "agent_0",
    "agent_1",
    "\u{0}",
    "\u{feff}é∑",
    "1e999",
];

fn number(x: f64) -> Value {
    Number::from_f64(x).map(Value::Number).unwrap_or(Value::Null)
}

fn integer(b: &mut Bytes) -> Value {
    match b.u8() % 10 {
        0 => Value::from(0u64),
        1 => Value::from(1u64),
        2 => Value::from(-1i64),
        3 => Value::from(u32::MAX as u64),
        4 => Value::from(u32::MAX as u64 + 1),
        5 => Value::from((1u64 << 53) + 1),
        6 => Value::from(i64::MIN),
        7 => Value::from(u64::MAX),
        8 => Value::from(b.u64()),
        _ => Value::from(b.u8() as u64),
    }
}

/// A scalar or small container from the palettes.
fn palette_value(b: &mut Bytes, depth: u32) -> Value {
    match b.u8() % 10 {
        0..=2 => number(EXTREMES[b.below(EXTREMES.len())]),
        3 => integer(b),
        4 => number(f64::from_bits(b.u64())),
        5 => Value::String(STRINGS[b.below(STRINGS.len())].into()),
        6 => {
            if b.bool() {
                Value::Bool(b.bool())
            } else {
                Value::Null
            }
        }
        7 if depth < 2 => Value::Array((0..b.below(7)).map(|_| palette_value(b, depth + 1)).collect()),
        8 if depth < 2 => {
            let mut m = Map::new();
            for _ in 0..b.below(3) {
                m.insert(STRINGS[b.below(STRINGS.len())].into(), palette_value(b, depth + 1));
            }
            Value::Object(m)
        }
        _ => number((b.u16() as f64 - 32768.0) / 64.0),
    }
}

/// A step of a path into a JSON value.
#[derive(Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn collect_paths(v: &Value, prefix: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                prefix.push(Step::Key(k.clone()));
                collect_paths(c, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                prefix.push(Step::Index(i));
                collect_paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn at<'v>(v: &'v mut Value, path: &[Step]) -> Option<&'v mut Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Step::Key(k), Value::Object(m)) => m.get_mut(k)?,
            (Step::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Apply up to `max_edits` edits chosen by `b` to `v`: a leaf replaced by an extreme number, a
/// huge integer, a string, a container or null, a number scaled, a key removed or an
/// unknown one added, an array element removed or repeated, one subtree copied over
/// another. With `leaves_only`, only existing scalars are replaced or scaled (the
/// structure stays that of the shipped config).
pub fn mutate(v: &mut Value, b: &mut Bytes, leaves_only: bool, max_edits: usize) {
    let edits = 1 + b.below(max_edits);
    for _ in 0..edits {
        if b.is_empty() {
            return;
        }
        let mut paths = Vec::new();
        collect_paths(v, &mut Vec::new(), &mut paths);
        if leaves_only {
            paths.retain(|p| at(v, p).is_some_and(|x| !x.is_object() && !x.is_array()));
        }
        if paths.is_empty() {
            return;
        }
        let path = paths[b.below(paths.len())].clone();
        let op = b.u8() % if leaves_only { 4 } else { 10 };
        if op == 7 || op == 8 {
            // edits of the parent: remove this entry, or repeat it
            let Some((last, parent_path)) = path.split_last() else { continue };
            let Some(parent) = at(v, parent_path) else { continue };
            match (last, parent) {
                (Step::Key(k), Value::Object(m)) if op == 7 => {
                    m.remove(k);
                }
                (Step::Index(i), Value::Array(a)) if op == 7 => {
                    a.remove(*i);
                }
                (Step::Index(i), Value::Array(a)) => {
                    let x = a[*i].clone();
                    a.push(x);
                }
                (_, Value::Object(m)) => {
                    m.insert("unknown_key".into(), palette_value(b, 0));
                }
                _ => {}
            }
            continue;
        }
        let donor = if op == 9 { at(v, &paths[b.below(paths.len())].clone()).map(|x| x.clone()) } else { None };
        let Some(target) = at(v, &path) else { continue };
        match op {
            0 => *target = number(EXTREMES[b.below(EXTREMES.len())]),
            1 => {
                let f = [-1.0, 0.0, 0.5, 2.0, 10.0, 1e6, 1e-6, 1e300][b.below(8)];
                *target = match target.as_f64() {
                    Some(x) => number(x * f),
                    None => integer(b),
                };
            }
            2 => {
                *target = match target {
                    Value::String(_) => Value::String(STRINGS[b.below(STRINGS.len())].into()),
                    _ => integer(b),
                }
            }
            3 => *target = palette_value(b, 0),
            4 => *target = palette_value(b, 0),
            5 => *target = Value::Array(Vec::new()),
            6 => *target = Value::Object(Map::new()),
            _ => {
                if let Some(d) = donor {
                    *target = d;
                }
            }
        }
    }
}
