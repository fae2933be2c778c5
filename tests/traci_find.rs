//! Binary search order of the launcher. A test binary of its own: it changes the environment.

use ceim::sumo::launch::{find_sumo, LaunchError};
use std::path::Path;

#[test]
fn sumo_binary_env_wins_and_wrappers_resolve_to_the_real_binary() {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv-sumo");
    // SUMO_BINARY pointing at the venv's Python wrapper gives the real ELF binary
    std::env::set_var("SUMO_BINARY", venv.join("bin/sumo"));
    let p = find_sumo(false).unwrap();
    assert!(p.ends_with("site-packages/sumo/bin/sumo"), "{}", p.display());
    // a SUMO_BINARY that does not exist is skipped; the checkout's venv is found next
    std::env::set_var("SUMO_BINARY", "/nonexistent/sumo");
    std::env::set_var("CEIM_SUMO_VENV", "/nonexistent/venv");
    let p = find_sumo(false).unwrap();
    assert!(p.starts_with(&venv), "{}", p.display());
    std::env::remove_var("SUMO_BINARY");
    std::env::remove_var("CEIM_SUMO_VENV");
    // the not-found message says how to install
    let e = LaunchError::NotFound { name: "sumo", searched: "x".into() };
    assert!(e.to_string().contains("bash scripts/setup-sumo"), "{e}");
}
