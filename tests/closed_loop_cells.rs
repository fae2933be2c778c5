//! The grid path of each vehicle is the cells its SUMO route really passes through: the cells
//! occupied in SUMO (vehicle centre from the fcd output) lie on the vehicle's grid path, every
//! path cell is visited, and the cell the planner placed the vehicle in at each cycle is the
//! cell SUMO reports it in at that time.

mod closed_loop_support;

use ceim::config::Scenario;
use ceim::core::geometry::RoutePolyline;
use ceim::core::ids::Cell;
use ceim::core::planner::Planner;
use ceim::report::metrics::{centre_from_front, parse_fcd};
use ceim::report::output::{read_csv, PlanRow, RunStatus};
use ceim::sumo::inputs::route_edges;
use ceim::sumo::net::Network;
use closed_loop_support::{root, run_scenario, tmp_dir};
use std::collections::{HashMap, HashSet};

fn parse_cell(s: &str) -> Cell {
    let (x, y) = s.split_once(':').unwrap();
    Cell::new(x.parse().unwrap(), y.parse().unwrap())
}

fn check(scenario: &str) {
    let out = tmp_dir(&format!("cells-{}", scenario.replace('/', "-")));
    let s = run_scenario(scenario, &out, None);
    assert!(matches!(s.status, RunStatus::Ok | RunStatus::Timeout), "{scenario}: {:?} {:?}", s.status, s.message);
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    let net = Network::load(&sc.sumo.net).unwrap();
    let planner = Planner::new(sc.planner.clone(), sc.geometry.clone()).unwrap();
    let grid = planner.grid();
    let cell = sc.planner.cell_size_m.0;
    let mut paths: HashMap<String, Vec<Cell>> = HashMap::new();
    // Bridging cells: added to keep the path 4-connected where the route cuts a cell corner;
    // their along-route range is empty and a vehicle need not enter them.
    let mut bridges: HashMap<String, Vec<bool>> = HashMap::new();
    let mut lengths = HashMap::new();
    for v in &sc.vehicles {
        let (from, to) = route_edges(v);
        let lp = net.lane_path(&from, v.lane, &to).unwrap();
        let route = RoutePolyline::new(lp.polyline).unwrap();
        let gp = grid.path_along(&route).unwrap();
        bridges.insert(v.id.clone(), (0..gp.len()).map(|i| gp.along_range(i).0 == gp.along_range(i).1).collect());
        paths.insert(v.id.clone(), gp.cells().to_vec());
        lengths.insert(v.id.clone(), sc.limits(v).length_m);
    }
    let fcd = parse_fcd(&out.join("sumo/fcd.xml")).unwrap();
    let mut occupied: HashMap<(String, i64), Cell> = HashMap::new();
    let mut visited: HashMap<&str, HashSet<Cell>> = HashMap::new();
    let mut off_path = 0usize;
    let mut in_grid = 0usize;
    for r in &fcd {
        let c = centre_from_front(r.front, r.angle_deg, lengths[&r.id]);
        let Some(gc) = grid.cell_of(c) else { continue };
        in_grid += 1;
        let path = &paths[&r.id];
        visited.entry(paths.keys().find(|k| **k == r.id).unwrap()).or_default().insert(gc);
        occupied.insert((r.id.clone(), (r.time.0 * 1000.0).round() as i64), gc);
        if !path.contains(&gc) {
            off_path += 1;
            // The centre is off the polyline only by the chord of a turn: within a fifth of a
            // cell of a path cell.
            let near = path.iter().any(|p| {
                let rc = grid.cell_rect(*p);
                let dx = (rc.x0.0 - c.x.0).max(c.x.0 - rc.x1.0).max(0.0);
                let dy = (rc.y0.0 - c.y.0).max(c.y.0 - rc.y1.0).max(0.0);
                dx.hypot(dy) <= 0.2 * cell
            });
            assert!(near, "{scenario}: {} at t={} in cell {gc:?}, far from its path", r.id, r.time.0);
        }
    }
    assert!(in_grid > 0);
    eprintln!("{scenario}: {off_path} of {in_grid} in-grid samples beside the path (chord of a turn)");
    // Every path cell from the first one occupied on is visited by an arrived vehicle.
    for v in s.vehicles.iter().filter(|v| v.arrived) {
        let seen = &visited[v.id.as_str()];
        let path = &paths[&v.id];
        let first = path.iter().position(|c| seen.contains(c)).expect("vehicle was on its path");
        for (i, c) in path.iter().enumerate().skip(first) {
            assert!(seen.contains(c) || bridges[&v.id][i], "{scenario}: {} never occupied its path cell {c:?}", v.id);
        }
    }
    // The planner's current cell (t = 0 of each planned trajectory) is where SUMO has the vehicle.
    // The planner locates cell boundaries along a route by sampling it every cell/8 (to within
    // cell/16), and a turning vehicle's centre sits off the centre line by the chord: a
    // mismatch is allowed only for the neighbouring cell, with the centre within cell/8 of the
    // planned cell.
    let plans: Vec<PlanRow> = read_csv(&out.join("plans.csv")).unwrap();
    let centres: HashMap<(String, i64), ceim::core::units::Point2> = fcd
        .iter()
        .map(|r| ((r.id.clone(), (r.time.0 * 1000.0).round() as i64), centre_from_front(r.front, r.angle_deg, lengths[&r.id])))
        .collect();
    let (mut same, mut total) = (0usize, 0usize);
    for p in plans.iter().filter(|p| p.status == "planned") {
        let planned = parse_cell(p.cells.split(';').next().unwrap());
        let key = (p.id.clone(), (p.t * 1000.0).round() as i64);
        let Some(actual) = occupied.get(&key) else { continue };
        total += 1;
        if *actual == planned {
            same += 1;
            continue;
        }
        let c = centres[&key];
        let rc = grid.cell_rect(planned);
        let dx = (rc.x0.0 - c.x.0).max(c.x.0 - rc.x1.0).max(0.0);
        let dy = (rc.y0.0 - c.y.0).max(c.y.0 - rc.y1.0).max(0.0);
        assert!(
            actual.manhattan(planned) == 1 && dx.hypot(dy) <= cell / 8.0,
            "{scenario}: cycle {} {} planned in {planned:?}, SUMO has its centre {c:?} in {actual:?}",
            p.cycle,
            p.id
        );
    }
    assert!(total > 10, "{scenario}: only {total} planned samples");
    eprintln!("{scenario}: planned cell = SUMO cell in {same} of {total} cycles, the rest at a cell boundary");
}

#[test]
fn lab_two_vehicle_cells() { check("scenarios/paper/two-vehicle.toml") }

#[test]
fn lab_turning_vehicles_cells() { check("scenarios/paper/four-vehicle-2.toml") }

#[test]
fn road_turning_vehicles_cells() { check("scenarios/road/four-vehicle-3.toml") }
