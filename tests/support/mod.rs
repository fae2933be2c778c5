//! What the integration tests share: the repository root and temporary folders named after the
//! test and the process (parallel test binaries do not collide). Each test file includes it
//! with `mod support;` and uses what it needs.
#![allow(dead_code)]

use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf { PathBuf::from(env!("CARGO_MANIFEST_DIR")) }

/// A temporary folder for one test, removed if it exists (not created).
pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ceim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A fresh, empty temporary folder for one test (created).
pub fn fresh_dir(name: &str) -> PathBuf {
    let d = tmp_dir(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}
