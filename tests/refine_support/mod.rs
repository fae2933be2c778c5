//! The stored planner corridors (`tests/fixtures/refine/planner_corridors.json`), shared by
//! `tests/refine_stages.rs` and `benches/refine.rs` (included there by `#[path]`).

use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::ids::Cell;
use ceim::core::refine::StartState;
use ceim::core::settings::VehicleLimits;
use ceim::core::units::Seconds;
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    step: f64,
    cells: Vec<Cell>,
    start: StartState,
}

#[derive(Deserialize)]
struct Fixture {
    frame: GridFrame,
    limits: VehicleLimits,
    cases: Vec<Case>,
}

/// Every stored corridor with its start state, and the vehicle limits they were planned with.
pub fn planner_corridors() -> (Vec<(Corridor, StartState)>, VehicleLimits) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/refine/planner_corridors.json");
    let f: Fixture = serde_json::from_str(&std::fs::read_to_string(path).expect("fixture")).expect("fixture JSON");
    let cs = f.cases.iter().map(|c| (Corridor::build(&c.cells, &f.frame, Seconds(c.step), c.start.pos).expect("corridor"), c.start)).collect();
    (cs, f.limits)
}
