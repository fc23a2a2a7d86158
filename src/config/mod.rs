//! Scenario configs: serde_json in, a validated [`Scenario`] out.
//!
//! Every field has a default (see the README's config reference); validation checks
//! types and ranges, the paper's Definition 1 at t = 0, Definition 2 for the goals,
//! Assumptions 2–3, and reports all violations at once with their field paths.

pub mod limits;
pub mod perturb;
pub mod random;
pub(crate) mod reader;
mod scenario;
mod validate;

pub use scenario::*;

use std::fmt;

/// One violated condition, at a field path such as `agents[2].radius`.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigIssue {
    pub path: String,
    pub message: String,
}

impl fmt::Display for ConfigIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

/// Why a config was rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {message}")]
    Io { path: String, message: String },
    #[error("invalid JSON at line {line}, column {column}: {message}")]
    Syntax { line: usize, column: usize, message: String },
    #[error("{}", format_issues(.0))]
    Invalid(Vec<ConfigIssue>),
}

fn format_issues(issues: &[ConfigIssue]) -> String {
    let mut s = format!("{} problem(s) in the config:", issues.len());
    for i in issues {
        s.push_str("\n  - ");
        s.push_str(&i.to_string());
    }
    s
}

impl ConfigError {
    /// The individual issues (a syntax or I/O error is one issue with an empty path).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        match self {
            ConfigError::Invalid(v) => v.clone(),
            other => vec![ConfigIssue { path: String::new(), message: other.to_string() }],
        }
    }
}

impl Scenario {
    /// Parse and validate a scenario from JSON text.
    pub fn from_json_str(text: &str) -> Result<Scenario, ConfigError> {
        // a repeated key is an issue at its path (serde_json alone keeps the last)
        let value = reader::parse_json(text, "")?;
        Scenario::from_value(&value)
    }

    /// Parse and validate a scenario from a JSON value.
    pub fn from_value(value: &serde_json::Value) -> Result<Scenario, ConfigError> {
        let mut r = reader::Reader::default();
        let parsed = scenario::parse(&mut r, value);
        match parsed {
            Some(s) if r.issues.is_empty() => {
                validate::validate(&mut r, &s);
                if r.issues.is_empty() {
                    Ok(s)
                } else {
                    Err(ConfigError::Invalid(r.issues))
                }
            }
            Some(s) => {
                // Structural problems found; still run the semantic checks that can run
                // so that all problems are reported together.
                validate::validate(&mut r, &s);
                Err(ConfigError::Invalid(r.issues))
            }
            None => Err(ConfigError::Invalid(r.issues)),
        }
    }

    /// Read, parse and validate a scenario file.
    pub fn from_path(path: &std::path::Path) -> Result<Scenario, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Scenario::from_json_str(&text)
    }
}
