//! Grid, route geometry, grid paths, A* and projection.

use ceim::core::geometry::{crossroad_route, RoutePolyline};
use ceim::core::grid::{Grid, GridPath, Projection};
use ceim::core::ids::Cell;
use ceim::core::settings::{Approach, CrossroadGeometry, PlannerSettings, Turn};
use ceim::core::units::{Meters, Point2};

fn lab(lanes: u32) -> (CrossroadGeometry, PlannerSettings) {
    (CrossroadGeometry { lanes_per_direction: lanes, ..Default::default() }, PlannerSettings::default())
}

fn road(lanes: u32, lane_w: f64, cell: f64) -> (CrossroadGeometry, PlannerSettings) {
    (
        CrossroadGeometry {
            lane_width_m: Meters(lane_w),
            lanes_per_direction: lanes,
            arm_length_m: Meters(80.0),
            control_zone_m: Meters(50.0),
        },
        PlannerSettings { cell_size_m: Meters(cell), ..Default::default() },
    )
}

/// The border side of the grid a cell lies on, if any.
fn border_side(g: &Grid, c: Cell) -> Vec<Approach> {
    let n = g.cells_per_axis() as i32 - 1;
    let mut v = Vec::new();
    if c.x == 0 {
        v.push(Approach::West);
    }
    if c.x == n {
        v.push(Approach::East);
    }
    if c.y == 0 {
        v.push(Approach::South);
    }
    if c.y == n {
        v.push(Approach::North);
    }
    v
}

fn check_path(g: &Grid, route: &RoutePolyline, p: &GridPath, approach: Approach, turn: Turn) {
    let cells = p.cells();
    assert!(cells.len() >= 2);
    // 4-connected, distinct, drivable.
    for w in cells.windows(2) {
        assert_eq!(w[0].manhattan(w[1]), 1, "{approach:?} {turn:?}: not 4-connected at {:?} -> {:?}", w[0], w[1]);
    }
    let mut sorted = cells.to_vec();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), cells.len(), "path revisits a cell");
    assert!(cells.iter().all(|&c| g.is_drivable(c)));
    // Starts on the approach's border, ends on the exit's border.
    assert!(border_side(g, cells[0]).contains(&approach), "{approach:?} {turn:?} starts at {:?}", cells[0]);
    let exit = approach.exit(turn);
    assert!(border_side(g, *cells.last().unwrap()).contains(&exit), "{approach:?} {turn:?} ends at {:?}", cells.last());
    // Matches the polyline: every route point inside the drivable grid is in a path cell, and
    // every non-bridging path cell contains the route point in the middle of its range.
    let len = route.length().0;
    for k in 0..=2000 {
        let q = route.point_at(Meters(len * k as f64 / 2000.0));
        if let Some(c) = g.cell_of(q).filter(|&c| g.is_drivable(c)) {
            assert!(cells.contains(&c), "{approach:?} {turn:?}: route point {q:?} in {c:?} not on the path");
        }
    }
    for (i, &c) in cells.iter().enumerate() {
        let (a, b) = p.along_range(i);
        if b.0 > a.0 {
            let q = route.point_at(Meters(0.5 * (a.0 + b.0)));
            assert_eq!(g.cell_of(q), Some(c), "{approach:?} {turn:?}: range of cell {i} does not lie in it");
        }
    }
}

#[test]
fn every_route_gives_a_connected_drivable_path_at_lab_and_road_scale() {
    let configs = [lab(1), lab(2), road(1, 3.2, 5.0), road(2, 3.5, 3.5), road(2, 3.2, 6.0)];
    for (geom, settings) in configs {
        let g = Grid::new(&geom, &settings).unwrap();
        for approach in Approach::ALL {
            for turn in [Turn::Straight, Turn::Left, Turn::Right] {
                for lane in 0..geom.lanes_per_direction {
                    let route = crossroad_route(&geom, approach, turn, lane).unwrap();
                    let p = g.path_along(&route).unwrap();
                    check_path(&g, &route, &p, approach, turn);
                }
            }
        }
    }
}

#[test]
fn grid_boundaries_meet_lane_boundaries() {
    // Cell size = lane width: the cells of the two directions never mix.
    let (geom, settings) = road(2, 3.5, 3.5);
    let g = Grid::new(&geom, &settings).unwrap();
    for lane in 0..2 {
        let east = g.path_along(&crossroad_route(&geom, Approach::West, Turn::Straight, lane).unwrap()).unwrap();
        let west = g.path_along(&crossroad_route(&geom, Approach::East, Turn::Straight, lane).unwrap()).unwrap();
        assert!(east.cells().iter().all(|c| g.cell_rect(*c).y1.0 <= 1e-9));
        assert!(west.cells().iter().all(|c| g.cell_rect(*c).y0.0 >= -1e-9));
        let row = east.cells()[0].y;
        assert!(east.cells().iter().all(|c| c.y == row));
    }
    // Centre on a cell corner.
    let c = g.cell_of(Point2::new(1e-6, 1e-6)).unwrap();
    assert!(g.cell_rect(c).x0.0.abs() < 1e-9 && g.cell_rect(c).y0.0.abs() < 1e-9);
}

#[test]
fn projection_follows_the_along_distance() {
    let (geom, settings) = lab(1);
    let g = Grid::new(&geom, &settings).unwrap();
    let route = crossroad_route(&geom, Approach::South, Turn::Left, 0).unwrap();
    let p = g.path_along(&route).unwrap();
    assert_eq!(p.project(Meters(0.0)), Projection::Before);
    assert_eq!(p.project(route.length()), Projection::After);
    let mut last = 0;
    for k in 0..=1000 {
        let s = route.length().0 * k as f64 / 1000.0;
        if let Projection::At(l) = p.project(Meters(s)) {
            assert!(l >= last, "projection went back");
            last = l;
            // The route point is in the projected cell, or on a bridging transition next to it.
            let c = g.cell_of(route.point_at(Meters(s)));
            if let Some(c) = c {
                assert!(c == p.cells()[l] || c.manhattan(p.cells()[l]) <= 1);
            }
        }
    }
    assert_eq!(last, p.len() - 1);
    // Every non-bridging cell projects from the middle of its range.
    for i in 0..p.len() {
        let (a, b) = p.along_range(i);
        if b.0 > a.0 {
            assert_eq!(p.project(Meters(0.5 * (a.0 + b.0))), Projection::At(i));
        }
    }
}

#[test]
fn diagonal_and_gap_steps_are_bridged() {
    let (geom, settings) = lab(1);
    let g = Grid::new(&geom, &settings).unwrap();
    // A diagonal polyline through the junction box from (-0.29, -0.29) to (0.29, 0.29),
    // continuing along the arms so it is anchored in drivable cells.
    let route = RoutePolyline::new(vec![
        Point2::new(-2.4, -0.15),
        Point2::new(-0.29, -0.29),
        Point2::new(0.29, 0.29),
        Point2::new(0.15, 2.39),
    ])
    .unwrap();
    let p = g.path_along(&route).unwrap();
    for w in p.cells().windows(2) {
        assert_eq!(w[0].manhattan(w[1]), 1);
    }
    // A route that jumps across a non-drivable corner is connected by A* through drivable cells.
    let route = RoutePolyline::new(vec![Point2::new(-2.0, -0.15), Point2::new(-0.15, -2.0)]).unwrap();
    let p = g.path_along(&route).unwrap();
    assert!(p.cells().iter().all(|&c| g.is_drivable(c)));
    for w in p.cells().windows(2) {
        assert_eq!(w[0].manhattan(w[1]), 1);
    }
}

#[test]
fn astar_finds_shortest_drivable_paths() {
    let (geom, settings) = lab(1);
    let g = Grid::new(&geom, &settings).unwrap();
    let a = Cell::new(0, 7);
    let b = Cell::new(8, 0);
    let p = g.astar_between(a, b).unwrap();
    // Around the corner: to the box column 7 or 8, then down; Manhattan distance is achievable.
    assert_eq!(p.len() as u32, a.manhattan(b) + 1);
    assert!(p.iter().all(|&c| g.is_drivable(c)));
    assert!(g.astar_between(Cell::new(0, 0), b).is_none(), "start not drivable");
    // To the exit of a route.
    let route = crossroad_route(&geom, Approach::West, Turn::Right, 0).unwrap();
    let to_exit = g.astar_to_exit(Cell::new(3, 7), &route).unwrap();
    assert_eq!(*to_exit.last().unwrap(), *g.path_along(&route).unwrap().cells().last().unwrap());
}
