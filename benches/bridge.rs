//! Hot paths of `ceim-bridge`: decoding one pose frame (JSON → planar pose → crossroad frame →
//! route projection), one control step of one car (pure pursuit + speed tracking), sampling a
//! refined trajectory into a reference, the footprint guard of four cars converging on the box
//! (one control tick), and encoding one command frame. Prints medians.

use ceim::bridge::bag::{cdr, BagMsg, BagWriter};
use ceim::bridge::config::{ControlConfig, LabConfig, LabFrame};
use ceim::bridge::gate::PoseGate;
use ceim::bridge::control::{track, CarModel, Observed, Reference};
use ceim::supervise::footprint::{footprint_guard, GuardCar};
use ceim::core::geometry::RoutePolyline;
use ceim::core::ids::VehicleId;
use ceim::bridge::rosbridge::{AckermannDrive, AckermannDriveStamped, Header, MsgType, Op, PoseStamped, RosVersion, Stamp};
use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::geometry::crossroad_route;
use ceim::core::ids::Cell;
use ceim::core::refine::{RefineOptions, Refiner, StartState};
use ceim::core::settings::{Approach, CrossroadGeometry, PlannerSettings, Turn, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use criterion::{criterion_group, Criterion};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

fn median_us(mut f: impl FnMut(), iters: usize) -> f64 {
    let mut v: Vec<f64> = (0..iters)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

struct Fixture {
    pose_frame: String,
    frame: LabFrame,
    route: ceim::core::geometry::RoutePolyline,
    reference: Reference,
    traj: ceim::core::refine::RefinedTrajectory,
    obs: Observed,
    car: CarModel,
    gains: ControlConfig,
}

fn fixture() -> Fixture {
    let geom = CrossroadGeometry::default();
    let route = crossroad_route(&geom, Approach::South, Turn::Left, 0).expect("route");
    let settings = PlannerSettings::default();
    let frame = GridFrame::new(Point2::new(-2.4, -2.4), Meters(0.3)).expect("frame");
    let cells: Vec<Cell> = [(8, 5), (8, 6), (8, 7), (8, 8), (7, 8), (6, 8)].iter().map(|&(x, y)| Cell::new(x, y)).collect();
    let start = StartState::from_speed_heading(frame.centre(cells[0]), MetersPerSecond(0.45), Radians(std::f64::consts::FRAC_PI_2), MetersPerSecond2(0.0));
    let corridor = Corridor::build(&cells, &frame, settings.step_s, start.pos).expect("corridor");
    let limits = VehicleLimits { max_accel_mps2: MetersPerSecond2(2.0), max_decel_mps2: MetersPerSecond2(3.0), ..VehicleLimits::default() };
    let mut refiner = Refiner::new(&settings, RefineOptions::default()).expect("refiner");
    let traj = refiner.refine(&corridor, &start, &limits).expect("refine").trajectory;
    let reference = Reference::from_refined(&traj, Seconds(0.0), Seconds(0.02), &route, Radians(std::f64::consts::FRAC_PI_2)).expect("reference");
    let header = Header { seq: 42, stamp: Stamp::from_secs_f64(1.7e9), frame_id: "world".into(), version: RosVersion::Ros1 };
    let pose_frame = Op::publish("/vrpn_client_node/car1/pose", &PoseStamped::planar_msg(header, 0.151, -0.62, 1.56)).encode();
    let along = route.project(start.pos);
    Fixture {
        pose_frame,
        frame: LabFrame::default(),
        obs: Observed { pos: Point2::new(0.152, -0.6), heading: Radians(1.55), speed: MetersPerSecond(0.45), along },
        route,
        reference,
        traj,
        car: CarModel { wheelbase: Meters(0.2), max_steer: Radians(0.6), max_speed: MetersPerSecond(1.0) },
        gains: ControlConfig::default(),
    }
}

/// Four cars, one per arm, straight, their fronts just inside the box at 0.5 m/s (the crossing
/// pairs conflict within the horizon, so the guard iterates).
fn guard_fixture() -> (Vec<VehicleId>, Vec<RoutePolyline>) {
    let geom = CrossroadGeometry::default();
    let ids = ["east_0", "north_0", "west_0", "south_0"].iter().map(VehicleId::new).collect();
    let routes = [Approach::West, Approach::South, Approach::East, Approach::North].iter().map(|&a| crossroad_route(&geom, a, Turn::Straight, 0).expect("route")).collect();
    (ids, routes)
}

fn guard_tick(ids: &[VehicleId], routes: &[RoutePolyline]) -> usize {
    let cars: Vec<GuardCar<'_>> = ids
        .iter()
        .zip(routes)
        .enumerate()
        .map(|(k, (id, r))| {
            let s = Meters(2.9 + 0.02 * k as f64);
            GuardCar {
                id,
                obs: Observed { pos: r.point_at(s), heading: r.heading_at(s), speed: MetersPerSecond(0.5), along: s },
                speed: MetersPerSecond(0.5),
                route: r,
                size: (Meters(0.3), Meters(0.15)),
                box_entry: Meters(3.0),
                box_exit: r.length() - Meters(3.0),
            }
        })
        .collect();
    footprint_guard(&cars, Seconds(0.6), Meters(0.02)).iter().filter(|y| y.is_some()).count()
}

fn decode_pose(f: &Fixture) -> Meters {
    let Ok(Op::Publish { msg, .. }) = Op::decode(&f.pose_frame) else { return Meters(f64::NAN) };
    let p = PoseStamped::from_json(&msg).and_then(|p| p.planar()).expect("pose");
    let (pos, _) = f.frame.to_crossroad(p.x, p.y, p.yaw);
    f.route.project(pos)
}

fn encode_command() -> String {
    let m = AckermannDriveStamped {
        header: Header { seq: 7, stamp: Stamp::from_secs_f64(12.5), frame_id: "base_link".into(), version: RosVersion::Ros1 },
        drive: AckermannDrive { steering_angle: 0.12, steering_angle_velocity: 0.0, speed: 0.45, acceleration: 0.0, jerk: 0.0 },
    };
    Op::publish("/car1/ackermann_cmd", &m).encode()
}

/// The CDR bytes of a command as the bag stores it.
fn cdr_command() -> usize {
    let m = AckermannDriveStamped {
        header: Header { seq: 7, stamp: Stamp::from_secs_f64(1.7e9), frame_id: "base_link".into(), version: RosVersion::Ros1 },
        drive: AckermannDrive { steering_angle: 0.12, steering_angle_velocity: 0.0, speed: 0.45, acceleration: 0.0, jerk: 0.0 },
    };
    cdr(&BagMsg::Drive(&m)).map_or(0, |b| b.len())
}

/// A bag with one command topic, and the message to write into it.
fn bag_fixture() -> (BagWriter, PathBuf, AckermannDriveStamped) {
    let dir = std::env::temp_dir().join(format!("ceim-bench-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let w = BagWriter::create(&dir, &[("/car1/ackermann_cmd".to_string(), MsgType::AckermannDriveStamped)]).expect("bag");
    let m = AckermannDriveStamped {
        header: Header { seq: 7, stamp: Stamp::from_secs_f64(1.7e9), frame_id: "base_link".into(), version: RosVersion::Ros1 },
        drive: AckermannDrive { steering_angle: 0.12, steering_angle_velocity: 0.0, speed: 0.45, acceleration: 0.0, jerk: 0.0 },
    };
    (w, dir, m)
}

fn print_medians() {
    let f = fixture();
    println!("bridge medians (µs):");
    println!("  decode pose frame + project  {:>8.2}", median_us(|| { black_box(decode_pose(&f)); }, 2000));
    println!("  control step (track)         {:>8.2}", median_us(|| { black_box(track(&f.reference, &f.route, &f.obs, Seconds(0.3), &f.car, &f.gains)); }, 2000));
    println!("  reference from refined (3 s) {:>8.2}", median_us(|| { let _ = black_box(Reference::from_refined(&f.traj, Seconds(0.0), Seconds(0.02), &f.route, Radians(0.0))); }, 500));
    let (ids, routes) = guard_fixture();
    assert!(guard_tick(&ids, &routes) > 0, "the guard fixture has no conflict");
    println!("  footprint guard (4 cars)     {:>8.2}", median_us(|| { black_box(guard_tick(&ids, &routes)); }, 2000));
    println!("  encode command frame         {:>8.2}", median_us(|| { black_box(encode_command()); }, 2000));
    let gate = PoseGate::of(&LabConfig::default());
    let prev = Some((1.0, Point2::new(0.15, -0.6)));
    println!("  pose gate                    {:>8.2}", median_us(|| { let _ = black_box(gate.check("world", Point2::new(0.152, -0.6), 1.01, prev, 1.0)); }, 2000));
    println!("  CDR of a command             {:>8.2}", median_us(|| { black_box(cdr_command()); }, 2000));
    let (mut w, dir, m) = bag_fixture();
    let mut ns = 1_700_000_000_000_000_000u64;
    println!("  bag: write a command         {:>8.2}", median_us(|| { ns += 20_000_000; w.write("/car1/ackermann_cmd", ns, &BagMsg::Drive(&m)).expect("write"); }, 2000));
    w.finish().expect("finish");
    let _ = std::fs::remove_dir_all(&dir);
}

fn bench(cr: &mut Criterion) {
    let f = fixture();
    let mut g = cr.benchmark_group("bridge");
    g.sample_size(30);
    g.bench_function("decode_pose", |b| b.iter(|| black_box(decode_pose(&f))));
    g.bench_function("track", |b| b.iter(|| black_box(track(&f.reference, &f.route, &f.obs, Seconds(0.3), &f.car, &f.gains))));
    g.bench_function("reference_from_refined", |b| b.iter(|| black_box(Reference::from_refined(&f.traj, Seconds(0.0), Seconds(0.02), &f.route, Radians(0.0)))));
    let (ids, routes) = guard_fixture();
    g.bench_function("footprint_guard_4", |b| b.iter(|| black_box(guard_tick(&ids, &routes))));
    g.bench_function("encode_command", |b| b.iter(|| black_box(encode_command())));
    g.bench_function("cdr_command", |b| b.iter(|| black_box(cdr_command())));
    let (mut w, dir, m) = bag_fixture();
    let mut ns = 1_700_000_000_000_000_000u64;
    g.bench_function("bag_write_command", |b| {
        b.iter(|| {
            ns += 20_000_000;
            w.write("/car1/ackermann_cmd", ns, &BagMsg::Drive(&m)).expect("write")
        })
    });
    g.finish();
    w.finish().expect("finish");
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);

fn main() {
    print_medians();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
