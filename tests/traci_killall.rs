//! `kill_all` (for Ctrl-C handlers) kills every SUMO of the process. A test binary of its own:
//! it would kill the SUMOs of tests running in parallel threads.

mod traci_support;

use traci_support::*;

fn four_straight() -> Vec<Veh<'static>> {
    vec![Veh { id: "n0", edges: "north_in south_out", depart: 0.0 }]
}

#[test]
fn kill_all_stops_every_sumo_of_the_process() {
    let dir = scratch("killall");
    let routes = lab_routes(&dir, &four_straight());
    let a = launch_lab(&dir, &routes, &[]);
    let dir2 = scratch("killall2");
    let b = launch_lab(&dir2, &routes, &[]);
    assert!(a.process.is_running() && b.process.is_running());
    let killed = ceim::sumo::launch::kill_all();
    assert!(killed >= 2, "killed {killed}");
    assert!(!a.process.is_running() && !b.process.is_running());
}

