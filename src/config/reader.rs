//! A JSON walker that records every problem with its field path, so that a config
//! reports all of its violations at once (`agents[2].radius: must be > 0, got -1`), and
//! the JSON text reader every config goes through ([`parse_json`]), which refuses a
//! repeated key instead of keeping the last one as serde_json does.

use std::cell::RefCell;
use std::fmt;
use std::ops::RangeInclusive;

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

use super::{ConfigError, ConfigIssue};

/// Parse JSON text into a value as `serde_json::from_str` does (the same numbers, the
/// same maps), except that a key repeated in one object is an issue at that field's path
/// (`agents[1].radius: duplicate key ...`; `root` prefixes the paths, as the config's
/// reader does). A syntax error is `ConfigError::Syntax`.
pub(crate) fn parse_json(text: &str, root: &str) -> Result<Value, ConfigError> {
    let duplicates = RefCell::new(Vec::new());
    let mut de = serde_json::Deserializer::from_str(text);
    let value = ValueSeed { path: root.to_string(), duplicates: &duplicates }
        .deserialize(&mut de)
        .and_then(|v| de.end().map(|()| v))
        .map_err(|e| ConfigError::Syntax { line: e.line(), column: e.column(), message: e.to_string() })?;
    let duplicates = duplicates.into_inner();
    if duplicates.is_empty() {
        Ok(value)
    } else {
        Err(ConfigError::Invalid(duplicates))
    }
}

/// Builds a `Value` while tracking the path of what it reads.
struct ValueSeed<'a> {
    path: String,
    duplicates: &'a RefCell<Vec<ConfigIssue>>,
}

impl<'de> DeserializeSeed<'de> for ValueSeed<'_> {
    type Value = Value;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for ValueSeed<'_> {
    type Value = Value;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
        Ok(Value::Bool(b))
    }
    fn visit_i64<E>(self, x: i64) -> Result<Value, E> {
        Ok(Value::from(x))
    }
    fn visit_u64<E>(self, x: u64) -> Result<Value, E> {
        Ok(Value::from(x))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, s: &str) -> Result<Value, E> {
        Ok(Value::String(s.to_owned()))
    }
    fn visit_string<E>(self, s: String) -> Result<Value, E> {
        Ok(Value::String(s))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        self.deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        loop {
            let seed = ValueSeed { path: index(&self.path, out.len()), duplicates: self.duplicates };
            match seq.next_element_seed(seed)? {
                Some(v) => out.push(v),
                None => return Ok(Value::Array(out)),
            }
        }
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = join(&self.path, &key);
            let v = map.next_value_seed(ValueSeed { path: path.clone(), duplicates: self.duplicates })?;
            if out.insert(key, v).is_some() {
                self.duplicates.borrow_mut().push(ConfigIssue {
                    path,
                    message: "duplicate key: a key may appear once per object (which value was meant is ambiguous)"
                        .into(),
                });
            }
        }
        Ok(Value::Object(out))
    }
}

pub(crate) type Obj = Map<String, Value>;

pub(crate) fn join(path: &str, key: &str) -> String {
    // An empty key still names a field: `[""]`, not the empty path of the whole document.
    if key.is_empty() {
        format!("{path}[\"\"]")
    } else if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

pub(crate) fn index(path: &str, i: usize) -> String {
    format!("{path}[{i}]")
}

/// Levenshtein distance, for "did you mean" suggestions on unknown fields.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

pub(crate) fn suggestion(unknown: &str, known: &[&str]) -> Option<String> {
    let best = known.iter().map(|k| (edit_distance(unknown, k), *k)).min_by_key(|(d, _)| *d)?;
    let limit = (unknown.len().max(best.1.len()) / 2).max(2);
    if best.0 <= limit {
        Some(best.1.to_string())
    } else {
        None
    }
}

pub(crate) fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

#[derive(Default)]
pub(crate) struct Reader {
    pub issues: Vec<ConfigIssue>,
}

impl Reader {
    pub fn err(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.issues.push(ConfigIssue { path: path.into(), message: message.into() });
    }

    /// `v` as an object whose keys are all in `known` (unknown keys are reported with a
    /// suggestion and otherwise ignored).
    pub fn object<'a>(&mut self, v: &'a Value, path: &str, known: &[&str]) -> Option<&'a Obj> {
        match v {
            Value::Object(m) => {
                for key in m.keys() {
                    if !known.contains(&key.as_str()) {
                        let p = join(path, key);
                        match suggestion(key, known) {
                            Some(s) => self.err(p, format!("unknown field; did you mean `{s}`?")),
                            None => self.err(p, format!("unknown field; expected one of: {}", known.join(", "))),
                        }
                    }
                }
                Some(m)
            }
            other => {
                self.err(path, format!("must be an object, got {}", type_name(other)));
                None
            }
        }
    }

    pub fn number(&mut self, v: &Value, path: &str) -> Option<f64> {
        match v.as_f64() {
            Some(x) if x.is_finite() => Some(x),
            _ => {
                self.err(path, format!("must be a finite number, got {}", type_name(v)));
                None
            }
        }
    }

    /// Optional number with a default; a present but mistyped value is reported and
    /// the default is returned so that validation can go on.
    pub fn f64_or(&mut self, m: &Obj, path: &str, key: &str, default: f64) -> f64 {
        match m.get(key) {
            None => default,
            Some(v) => self.number(v, &join(path, key)).unwrap_or(default),
        }
    }

    pub fn f64_req(&mut self, m: &Obj, path: &str, key: &str) -> Option<f64> {
        match m.get(key) {
            None => {
                self.err(join(path, key), "is required");
                None
            }
            Some(v) => self.number(v, &join(path, key)),
        }
    }

    /// Optional number with a default that must lie in `limit`: a value outside it is
    /// reported with the limit and the default is returned (never clamped).
    pub fn limited_or(&mut self, m: &Obj, path: &str, key: &str, default: f64, limit: &super::limits::Limit) -> f64 {
        let x = self.f64_or(m, path, key, default);
        if let Some(message) = limit.violation(x) {
            self.err(join(path, key), message);
            return default;
        }
        x
    }

    pub fn bool_or(&mut self, m: &Obj, path: &str, key: &str, default: bool) -> bool {
        match m.get(key) {
            None => default,
            Some(Value::Bool(b)) => *b,
            Some(v) => {
                self.err(join(path, key), format!("must be true or false, got {}", type_name(v)));
                default
            }
        }
    }

    pub fn uint_or(&mut self, m: &Obj, path: &str, key: &str, default: u64) -> u64 {
        match m.get(key) {
            None => default,
            Some(v) => match v.as_u64() {
                Some(x) => x,
                None => {
                    self.err(join(path, key), format!("must be a non-negative integer, got {v}"));
                    default
                }
            },
        }
    }

    /// Optional count with a default that must lie in `range`: a value outside it is
    /// reported with the range and the default is returned (never clamped).
    pub fn count_or(&mut self, m: &Obj, path: &str, key: &str, default: u64, range: RangeInclusive<u64>) -> u64 {
        let x = self.uint_or(m, path, key, default);
        if !range.contains(&x) {
            self.err(join(path, key), format!("must be in {}..={}, got {x}", range.start(), range.end()));
            return default;
        }
        x
    }

    pub fn string_or(&mut self, m: &Obj, path: &str, key: &str, default: &str) -> String {
        match m.get(key) {
            None => default.to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(v) => {
                self.err(join(path, key), format!("must be a string, got {}", type_name(v)));
                default.to_string()
            }
        }
    }

    /// A numeric array; `lens` lists the accepted lengths (empty: any length).
    pub fn vector(&mut self, v: &Value, path: &str, lens: &[usize]) -> Option<Vec<f64>> {
        let Value::Array(items) = v else {
            self.err(path, format!("must be an array of numbers, got {}", type_name(v)));
            return None;
        };
        if !lens.is_empty() && !lens.contains(&items.len()) {
            let want: Vec<String> = lens.iter().map(|l| l.to_string()).collect();
            self.err(path, format!("must have {} elements, got {}", want.join(" or "), items.len()));
            return None;
        }
        let mut out = Vec::with_capacity(items.len());
        let mut ok = true;
        for (i, x) in items.iter().enumerate() {
            match self.number(x, &index(path, i)) {
                Some(x) => out.push(x),
                None => ok = false,
            }
        }
        ok.then_some(out)
    }

    pub fn vector_req(&mut self, m: &Obj, path: &str, key: &str, lens: &[usize]) -> Option<Vec<f64>> {
        match m.get(key) {
            None => {
                self.err(join(path, key), "is required");
                None
            }
            Some(v) => self.vector(v, &join(path, key), lens),
        }
    }

    pub fn vec3_or(&mut self, m: &Obj, path: &str, key: &str, default: [f64; 3]) -> [f64; 3] {
        match m.get(key) {
            None => default,
            Some(v) => match self.vector(v, &join(path, key), &[3]) {
                Some(x) => [x[0], x[1], x[2]],
                None => default,
            },
        }
    }

    pub fn array<'a>(&mut self, v: &'a Value, path: &str) -> Option<&'a Vec<Value>> {
        match v {
            Value::Array(a) => Some(a),
            other => {
                self.err(path, format!("must be an array, got {}", type_name(other)));
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_keys_are_issues_at_their_paths_and_values_match_serde_json() {
        let text = r#"{"a": 1, "b": {"c": [1, {"d": 2, "d": 3}], "c": 0}, "a": 2.5}"#;
        let ConfigError::Invalid(issues) = parse_json(text, "").unwrap_err() else { panic!("not Invalid") };
        let paths: Vec<&str> = issues.iter().map(|i| i.path.as_str()).collect();
        assert_eq!(paths, ["b.c[1].d", "b.c", "a"]);
        assert!(issues[0].message.contains("duplicate key"));
        let ok = r#"{"x": [1, -2, 3.5, 1e300, null, true, "s", {"y": {}}], "z": 18446744073709551615}"#;
        assert_eq!(parse_json(ok, "").unwrap(), serde_json::from_str::<Value>(ok).unwrap());
        assert!(matches!(parse_json("{\"a\": 1} x", ""), Err(ConfigError::Syntax { .. })));
        assert!(matches!(parse_json("{\"a\": }", ""), Err(ConfigError::Syntax { line: 1, .. })));
    }

    #[test]
    fn suggests_close_names_only() {
        let known = ["radius", "sensing_range", "detection_range"];
        assert_eq!(suggestion("raduis", &known).as_deref(), Some("radius"));
        assert_eq!(suggestion("sensing_rang", &known).as_deref(), Some("sensing_range"));
        assert_eq!(suggestion("colour", &known), None);
    }
}
