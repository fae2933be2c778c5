//! Run metrics and SUMO output parsing.
//!
//! Definitions (the same for every method, so runs compare):
//! - **centre**: SUMO reports a vehicle's *front bumper* position `(x, y)` and its heading as a
//!   navigational angle (degrees, 0 = north, clockwise). The centre is the front bumper moved back
//!   by half the vehicle length along the heading ([`centre_from_front`]).
//! - **`d_min_m`**: the minimum, over all simulation steps and all pairs of vehicles from
//!   *different* approaches present in the same step, of the centre-to-centre distance.
//! - **`t_total_s`**: simulation time from the start of the run (t = 0) until the last vehicle's
//!   centre leaves the control zone (|x| ≤ z and |y| ≤ z, z = `geometry.control_zone_m`) for the
//!   last time, or arrives.
//! - **brake** (a stop after moving): a vehicle counts one brake each time its speed falls below
//!   `0.05 · v_max` after having exceeded `0.2 · v_max` since its previous brake (or since it
//!   departed). A vehicle inserted at rest that simply starts does not brake; each full stop of a
//!   moving vehicle counts once, however long it stands.
//! - **collisions**: the entries of SUMO's collision output (`--collision-output`), which SUMO
//!   writes with `--collision.check-junctions` on, so crossings inside the junction count.
//! - **overlaps**: a second, geometric judge. SUMO checks junction collisions only between
//!   vehicles on *foe* internal lanes; two lanes SUMO does not consider foes (e.g. opposite left
//!   turns, which at lab scale pass through the same spot at the junction centre) can overlap
//!   unseen. Every step, each pair of vehicle bodies (rectangles length × width around the
//!   centre, along the heading) is tested for intersection; each episode of a pair overlapping
//!   counts once.

use crate::core::units::{Meters, Point2, Seconds};
use quick_xml::events::{BytesStart, Event};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Why a SUMO output file could not be read or parsed.
pub type OutputParseError = crate::error::FileError;

/// One vehicle in one `<timestep>` of SUMO's fcd output.
#[derive(Debug, Clone, PartialEq)]
pub struct FcdRecord {
    /// Simulation time, in seconds.
    pub time: Seconds,
    /// Vehicle id.
    pub id: String,
    /// Front bumper position.
    pub front: Point2,
    /// Navigational angle in degrees (0 = north, clockwise).
    pub angle_deg: f64,
    /// Speed, in metres per second.
    pub speed: f64,
    /// Acceleration, in metres per second squared (needs `--fcd-output.acceleration`).
    pub accel: f64,
    /// Lane id.
    pub lane: String,
    /// Position on the lane (front bumper), in metres.
    pub pos: f64,
}

/// One entry of SUMO's collision output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollisionEvent {
    /// Simulation time, in seconds.
    pub time_s: f64,
    /// SUMO's collision type (`collision`, `frontal`, `junction`, …).
    pub kind: String,
    /// The colliding vehicle.
    pub collider: String,
    /// The vehicle hit.
    pub victim: String,
    /// Lane of the collision.
    pub lane: String,
}

/// One entry of SUMO's tripinfo output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TripInfo {
    /// Vehicle id.
    pub id: String,
    /// Insertion time, in seconds.
    pub depart_s: f64,
    /// Arrival time, in seconds.
    pub arrival_s: f64,
    /// Route length, in metres.
    pub route_length_m: f64,
    /// Number of times SUMO counted the vehicle as waiting (speed < 0.1 m/s).
    pub waiting_count: u32,
    /// Time spent waiting, in seconds.
    pub waiting_time_s: f64,
    /// SUMO's `timeLoss`: time lost to driving below the ideal speed, in seconds (0 if absent).
    pub time_loss_s: f64,
    /// SUMO's `departDelay`: insertion later than scheduled (blocked insertion point), in
    /// seconds (0 if absent).
    pub depart_delay_s: f64,
}

fn attr(e: &BytesStart, name: &str) -> Option<String> {
    e.attributes().flatten().find(|a| AsRef::<str>::as_ref(&a.key) == name).map(|a| a.value.into_owned())
}

/// Visit every element (start or empty tag) of an XML file.
fn for_each_element(path: &Path, mut f: impl FnMut(&BytesStart) -> Result<(), String>) -> Result<(), OutputParseError> {
    let text = OutputParseError::read(path)?;
    let perr = |message: String| OutputParseError::parse(path, message);
    let mut reader = quick_xml::Reader::from_str(&text);
    loop {
        match reader.read_event() {
            Ok(Event::Start(e)) | Ok(Event::Empty(e)) => f(&e).map_err(perr)?,
            Ok(Event::Eof) => return Ok(()),
            Ok(_) => {}
            // A run killed mid-way leaves a truncated file: keep what was read.
            Err(e) => {
                let pos = reader.buffer_position() as usize;
                if pos + 64 >= text.len() {
                    return Ok(());
                }
                return Err(perr(format!("XML error at byte {pos}: {e}")));
            }
        }
    }
}

fn num(e: &BytesStart, name: &str, what: &str) -> Result<f64, String> {
    attr(e, name)
        .ok_or_else(|| format!("{what}: missing {name}"))?
        .parse::<f64>()
        .map_err(|_| format!("{what}: {name} is not a number"))
}

/// Read SUMO's fcd output (`--fcd-output`).
pub fn parse_fcd(path: &Path) -> Result<Vec<FcdRecord>, OutputParseError> {
    let mut out = Vec::new();
    let mut time = 0.0;
    for_each_element(path, |e| {
        match AsRef::<str>::as_ref(&e.name()) {
            "timestep" => time = num(e, "time", "<timestep>")?,
            "vehicle" => {
                let id = attr(e, "id").ok_or("<vehicle> without id")?;
                let what = format!("vehicle {id} at t={time}");
                out.push(FcdRecord {
                    time: Seconds(time),
                    front: Point2::new(num(e, "x", &what)?, num(e, "y", &what)?),
                    angle_deg: num(e, "angle", &what)?,
                    speed: num(e, "speed", &what)?,
                    accel: attr(e, "acceleration").and_then(|a| a.parse().ok()).unwrap_or(0.0),
                    lane: attr(e, "lane").unwrap_or_default(),
                    pos: attr(e, "pos").and_then(|a| a.parse().ok()).unwrap_or(0.0),
                    id,
                });
            }
            _ => {}
        }
        Ok(())
    })?;
    Ok(out)
}

/// Every element named `name` of an output file, read by `read`.
fn elements<T>(path: &Path, name: &str, mut read: impl FnMut(&BytesStart) -> Result<T, String>) -> Result<Vec<T>, OutputParseError> {
    let mut out = Vec::new();
    for_each_element(path, |e| {
        if AsRef::<str>::as_ref(&e.name()) == name {
            out.push(read(e)?);
        }
        Ok(())
    })?;
    Ok(out)
}

/// Read SUMO's collision output (`--collision-output`).
pub fn parse_collisions(path: &Path) -> Result<Vec<CollisionEvent>, OutputParseError> {
    elements(path, "collision", |e| {
        Ok(CollisionEvent {
            time_s: num(e, "time", "<collision>")?,
            kind: attr(e, "type").unwrap_or_default(),
            collider: attr(e, "collider").unwrap_or_default(),
            victim: attr(e, "victim").unwrap_or_default(),
            lane: attr(e, "lane").unwrap_or_default(),
        })
    })
}

/// Read SUMO's tripinfo output (`--tripinfo-output`).
pub fn parse_tripinfo(path: &Path) -> Result<Vec<TripInfo>, OutputParseError> {
    elements(path, "tripinfo", |e| {
        let id = attr(e, "id").ok_or("<tripinfo> without id")?;
        let what = format!("tripinfo {id}");
        Ok(TripInfo {
            depart_s: num(e, "depart", &what)?,
            arrival_s: num(e, "arrival", &what)?,
            route_length_m: num(e, "routeLength", &what)?,
            waiting_count: num(e, "waitingCount", &what)? as u32,
            waiting_time_s: num(e, "waitingTime", &what)?,
            time_loss_s: attr(e, "timeLoss").and_then(|a| a.parse().ok()).unwrap_or(0.0),
            depart_delay_s: attr(e, "departDelay").and_then(|a| a.parse().ok()).unwrap_or(0.0),
            id,
        })
    })
}

/// A vehicle's centre from SUMO's front bumper position, navigational angle (degrees, 0 = north,
/// clockwise) and length.
pub fn centre_from_front(front: Point2, angle_deg: f64, length: Meters) -> Point2 {
    let a = angle_deg.to_radians();
    // Heading unit vector in the world frame: (sin a, cos a).
    Point2::new(front.x.0 - 0.5 * length.0 * a.sin(), front.y.0 - 0.5 * length.0 * a.cos())
}

/// Heading in radians counter-clockwise from east, from SUMO's navigational angle in degrees.
pub fn heading_from_nav(angle_deg: f64) -> f64 {
    (90.0 - angle_deg).to_radians()
}

/// The closest pair seen so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosestPair {
    /// Centre-to-centre distance, in metres.
    pub d_m: f64,
    /// Simulation time at which the minimum happened, in seconds.
    pub time_s: f64,
    /// The first vehicle of the closest pair (id; the smaller of the two ids).
    pub a: String,
    /// The second vehicle of the closest pair (id; the larger of the two, of another approach).
    pub b: String,
}

/// Running minimum of the centre-to-centre distance between vehicles of different groups
/// (approaches), fed one simulation step at a time.
#[derive(Debug, Clone, Default)]
pub struct MinDistance {
    best: Option<ClosestPair>,
}

impl MinDistance {
    /// Feed one step: `(id, group, centre)` of every vehicle present.
    pub fn step<G: PartialEq>(&mut self, time: Seconds, vehicles: &[(&str, G, Point2)]) {
        for (i, (ia, ga, pa)) in vehicles.iter().enumerate() {
            for (ib, gb, pb) in &vehicles[i + 1..] {
                if ga == gb {
                    continue;
                }
                let d = pa.dist(*pb).0;
                if self.best.as_ref().is_none_or(|b| d < b.d_m) {
                    let (a, b) = if ia <= ib { (ia, ib) } else { (ib, ia) };
                    self.best = Some(ClosestPair { d_m: d, time_s: time.0, a: a.to_string(), b: b.to_string() });
                }
            }
        }
    }
    /// The closest pair, if two vehicles of different groups were ever present together.
    pub fn result(&self) -> Option<&ClosestPair> { self.best.as_ref() }
}

/// Counts stops after moving (see the module docs), one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakeCounter {
    v_max: f64,
    moving: bool,
    /// Number of brakes so far.
    pub count: u32,
}

impl BrakeCounter {
    /// Fraction of `v_max` a vehicle must exceed to count as moving.
    pub const MOVING: f64 = 0.2;
    /// Fraction of `v_max` below which a moving vehicle has stopped.
    pub const STOPPED: f64 = 0.05;
    /// A counter for a vehicle with maximal speed `v_max` (m/s).
    pub fn new(v_max: f64) -> Self { Self { v_max, moving: false, count: 0 } }
    /// Feed the vehicle's speed (m/s) at the next step.
    pub fn step(&mut self, speed: f64) {
        if speed > Self::MOVING * self.v_max {
            self.moving = true;
        } else if self.moving && speed < Self::STOPPED * self.v_max {
            self.moving = false;
            self.count += 1;
        }
    }
}

/// A vehicle body (the supervisor's one rectangle-overlap test).
pub use crate::supervise::body::Body;

/// One episode of two vehicle bodies overlapping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OverlapEvent {
    /// When the overlap began, in seconds.
    pub time_s: f64,
    /// The two vehicles (sorted).
    pub a: String,
    /// The two vehicles (sorted).
    pub b: String,
}

/// Detects body overlaps step by step (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct OverlapDetector {
    active: std::collections::HashSet<(String, String)>,
    /// Every overlap episode so far.
    pub events: Vec<OverlapEvent>,
}

impl OverlapDetector {
    /// Feed one step: every vehicle present with its body.
    pub fn step(&mut self, time: Seconds, bodies: &[(&str, Body)]) {
        let mut now = std::collections::HashSet::new();
        for (i, (ia, ba)) in bodies.iter().enumerate() {
            for (ib, bb) in &bodies[i + 1..] {
                if ba.overlaps(bb) {
                    let key = if ia <= ib { (ia.to_string(), ib.to_string()) } else { (ib.to_string(), ia.to_string()) };
                    if !self.active.contains(&key) {
                        self.events.push(OverlapEvent { time_s: time.0, a: key.0.clone(), b: key.1.clone() });
                    }
                    now.insert(key);
                }
            }
        }
        self.active = now;
    }
}

/// Whether a centre lies in the control zone (|x| ≤ z and |y| ≤ z).
pub fn in_zone(c: Point2, zone: Meters) -> bool {
    c.x.0.abs() <= zone.0 && c.y.0.abs() <= zone.0
}

/// Median and 95th percentile (nearest rank) of a sample, `None` when empty.
pub fn median_p95(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1;
    Some((median, v[rank]))
}

/// `d_min` recomputed from SUMO's fcd output: `group` and `length` per vehicle id (vehicles not
/// listed are ignored).
pub fn d_min_from_fcd<G: PartialEq + Copy>(fcd: &[FcdRecord], info: &HashMap<String, (G, Meters)>) -> Option<ClosestPair> {
    let mut md = MinDistance::default();
    let mut i = 0;
    while i < fcd.len() {
        let t = fcd[i].time;
        let mut step: Vec<(&str, G, Point2)> = Vec::new();
        while i < fcd.len() && fcd[i].time == t {
            let r = &fcd[i];
            if let Some(&(g, len)) = info.get(&r.id) {
                step.push((r.id.as_str(), g, centre_from_front(r.front, r.angle_deg, len)));
            }
            i += 1;
        }
        md.step(t, &step);
    }
    md.result().cloned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_is_behind_front() {
        // Heading east (90°): centre is half a length west of the front.
        let c = centre_from_front(Point2::new(1.0, 0.0), 90.0, Meters(0.3));
        assert!((c.x.0 - 0.85).abs() < 1e-12 && c.y.0.abs() < 1e-12);
        // Heading north (0°).
        let c = centre_from_front(Point2::new(0.0, 1.0), 0.0, Meters(0.3));
        assert!((c.y.0 - 0.85).abs() < 1e-12);
        assert!((heading_from_nav(0.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn brakes_count_stops_after_moving() {
        let mut b = BrakeCounter::new(1.0);
        for v in [0.0, 0.1, 0.3, 0.5, 0.04, 0.0, 0.0, 0.03, 0.5, 0.6, 0.01, 0.5] {
            b.step(v);
        }
        assert_eq!(b.count, 2);
        // Slowing without stopping is not a brake.
        let mut b = BrakeCounter::new(1.0);
        for v in [1.0, 0.1, 0.06, 1.0] {
            b.step(v);
        }
        assert_eq!(b.count, 0);
    }

    #[test]
    fn min_distance_ignores_same_group() {
        let mut m = MinDistance::default();
        m.step(Seconds(0.0), &[("a", 1, Point2::new(0.0, 0.0)), ("b", 1, Point2::new(0.1, 0.0)), ("c", 2, Point2::new(3.0, 4.0))]);
        m.step(Seconds(0.1), &[("a", 1, Point2::new(0.0, 0.0)), ("c", 2, Point2::new(0.0, 2.0))]);
        let r = m.result().unwrap();
        assert_eq!((r.d_m, r.time_s, r.a.as_str(), r.b.as_str()), (2.0, 0.1, "a", "c"));
    }

    #[test]
    fn bodies_overlap() {
        let car = |x: f64, y: f64, h: f64| Body { centre: Point2::new(x, y), heading: h, length: 0.3, width: 0.15 };
        // Crossing at right angles through the same point.
        assert!(car(0.0, 0.0, 0.0).overlaps(&car(0.0, 0.0, 1.57)));
        // One ahead of the other on a lane: touching is not overlapping.
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.3, 0.0, 0.0)));
        assert!(car(0.0, 0.0, 0.0).overlaps(&car(0.29, 0.0, 0.0)));
        // Side by side on adjacent 0.3 m lanes.
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.0, 0.3, std::f64::consts::PI)));
        // Diagonal bodies whose bounding boxes intersect but bodies do not.
        let d = std::f64::consts::FRAC_PI_4;
        assert!(!car(0.0, 0.0, d).overlaps(&car(0.16, -0.16, d)));
        let mut det = OverlapDetector::default();
        for t in 0..3 {
            det.step(Seconds(t as f64), &[("a", car(0.0, 0.0, 0.0)), ("b", car(0.1, 0.0, 1.57))]);
        }
        det.step(Seconds(3.0), &[("a", car(0.0, 0.0, 0.0)), ("b", car(1.0, 0.0, 1.57))]);
        det.step(Seconds(4.0), &[("b", car(0.1, 0.0, 1.57)), ("a", car(0.0, 0.0, 0.0))]);
        assert_eq!(det.events.len(), 2);
        assert_eq!((det.events[1].a.as_str(), det.events[1].time_s), ("a", 4.0));
    }

    #[test]
    fn percentiles() {
        assert_eq!(median_p95(&[3.0, 1.0, 2.0]), Some((2.0, 3.0)));
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(median_p95(&v), Some((50.5, 95.0)));
        assert_eq!(median_p95(&[]), None);
    }

    #[test]
    fn parses_sumo_outputs() {
        let dir = std::env::temp_dir().join(format!("ceim-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fcd = dir.join("fcd.xml");
        std::fs::write(&fcd, r#"<fcd-export><timestep time="0.00"><vehicle id="w" x="-1.80" y="-0.15" angle="90.00" type="car" speed="1.00" pos="1.50" lane="west_in_0" slope="0.00" acceleration="0.00"/>
            <vehicle id="s" x="0.15" y="-1.80" angle="0.00" type="car" speed="1.00" pos="1.50" lane="south_in_0" acceleration="-0.5"/></timestep>
            <timestep time="0.05"><vehicle id="w" x="-1.75" y="-0.15" angle="90.00" speed="1.00" pos="1.55" lane="west_in_0"/></timestep></fcd-export>"#).unwrap();
        let recs = parse_fcd(&fcd).unwrap();
        assert_eq!(recs.len(), 3);
        assert_eq!((recs[1].id.as_str(), recs[1].accel, recs[2].time), ("s", -0.5, Seconds(0.05)));
        let info: HashMap<String, (u8, Meters)> = [("w".to_string(), (0, Meters(0.3))), ("s".to_string(), (1, Meters(0.3)))].into();
        let d = d_min_from_fcd(&recs, &info).unwrap();
        let want = Point2::new(-1.95, -0.15).dist(Point2::new(0.15, -1.95)).0;
        assert!((d.d_m - want).abs() < 1e-12);
        let col = dir.join("col.xml");
        std::fs::write(&col, r#"<collisions><collision time="3.10" type="junction" lane=":C_1_0" pos="0.5" collider="a" victim="b" colliderType="car" victimType="car" colliderSpeed="1" victimSpeed="1"/></collisions>"#).unwrap();
        let c = parse_collisions(&col).unwrap();
        assert_eq!((c.len(), c[0].kind.as_str(), c[0].collider.as_str()), (1, "junction", "a"));
        let bad = dir.join("bad.xml");
        std::fs::write(&bad, r#"<collisions><collision type="x"/></collisions>"#).unwrap();
        let e = parse_collisions(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.xml") && e.contains("time"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
