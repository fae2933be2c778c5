//! ROS time in what the bridge sends: command and path stamps come from the poses' clock (here
//! a simulated mocap clock 100 s ahead of this machine's wall clock), the stops at connect and
//! at shutdown are stamped like every other command, stamps never go back on a topic, and each
//! topic has its own ROS 1 `seq` (1, 2, 3, …).

mod bridge_common;
use bridge_common::*;
use std::time::Duration;

#[test]
fn stamps_follow_the_pose_clock_monotone_per_topic_with_per_topic_seq() {
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.stamp_offset_s = 100.0;
    let mut r = start(cfg);
    assert!(r.wait_for(Duration::from_secs(8), |r| r.states().iter().any(|s| s.speed > 0.2)), "no car drove");
    std::thread::sleep(Duration::from_millis(1000));
    r.finish();
    std::thread::sleep(Duration::from_millis(200));
    let wall = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
    let cmds = r.sim.commands();
    for (car, c) in r.cfg.cars.iter().enumerate() {
        let mine: Vec<_> = cmds.iter().filter(|x| x.car == car).collect();
        assert!(mine.len() > 50, "{}: {} commands", c.id, mine.len());
        // Per-topic seq: 1, 2, 3, ... on this car's command topic, whatever the other topics send.
        for (k, x) in mine.iter().enumerate() {
            assert_eq!(x.seq as usize, k + 1, "{}: command {k} has seq {}", c.id, x.seq);
        }
        // Stamps strictly increase, the stops at connect and shutdown included.
        for w in mine.windows(2) {
            assert!(w[1].stamp > w[0].stamp, "{}: stamp went from {:.9} to {:.9}", c.id, w[0].stamp, w[1].stamp);
        }
        let (first, last) = (mine[0], mine[mine.len() - 1]);
        assert_eq!(first.speed, 0.0, "{}: first command is the connect stop", c.id);
        assert_eq!(last.speed, 0.0, "{}: last command is the shutdown stop", c.id);
        // Before any pose: the epoch wall clock (not 0).
        assert!((first.stamp - (wall - 5.0)).abs() < 10.0, "{}: connect stop stamped {:.3} (wall now {wall:.3})", c.id, first.stamp);
        // Once poses have come: the poses' clock, 100 s ahead of the wall clock, a few ms
        // behind the mocap clock at receipt (the poses' latency and the loopback hops).
        let mut worst: f64 = 0.0;
        for x in mine.iter().filter(|x| x.t > first.t + 0.5) {
            let behind = r.sim.stamp_at(x.t) - x.stamp;
            worst = worst.max(behind.abs());
            assert!((-0.002..0.06).contains(&behind), "{}: command at {:.3} s stamped {behind:.4} s behind the mocap clock", c.id, x.t);
        }
        eprintln!("{}: {} commands, seq 1..{}, stamps at most {:.1} ms from the mocap clock at receipt", c.id, mine.len(), mine.len(), worst * 1e3);
        assert!(last.stamp > wall + 90.0, "{}: shutdown stop stamped {:.3}, wall clock {wall:.3}", c.id, last.stamp);
        // Paths: the poses' clock too, increasing.
        let paths: Vec<_> = r.sim.paths().into_iter().filter(|p| p.car == car).collect();
        assert!(paths.len() > 3, "{}: {} paths", c.id, paths.len());
        for w in paths.windows(2) {
            assert!(w[1].stamp > w[0].stamp, "{}: path stamps {:.9} -> {:.9}", c.id, w[0].stamp, w[1].stamp);
        }
        for p in &paths {
            let behind = r.sim.stamp_at(p.t) - p.stamp;
            assert!((-0.002..0.06).contains(&behind), "{}: path at {:.3} s stamped {behind:.4} s behind the mocap clock", c.id, p.t);
        }
    }
}
