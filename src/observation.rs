//! Per-agent observation vectors built from local views (issue 3).
