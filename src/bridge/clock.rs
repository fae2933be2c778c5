//! ROS time for what the bridge sends, pure (local time is an argument).
//!
//! * [`RosClock`]: ROS time from the bridge's monotonic clock plus an offset: the motion-capture
//!   poses' clock once poses carrying stamps have arrived (the median of `stamp − receipt`
//!   over the last [`OFFSET_SAMPLES`] poses, so one odd stamp does not move it), else the epoch
//!   wall clock (poses without stamps, or none yet).
//! * [`Stamper`]: per topic, a stamp that never goes back (a stamp not after the previous one on
//!   the topic becomes the previous + 1 ns) and the ROS 1 `seq` (1, 2, … per topic).

use super::rosbridge::Stamp;
use std::collections::{HashMap, VecDeque};

/// Poses whose `stamp − receipt` offsets the pose clock's median is taken over.
pub const OFFSET_SAMPLES: usize = 51;

/// Where the stamps come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockSource {
    /// The epoch wall clock (no stamped pose yet).
    Wall,
    /// The poses' clock.
    Poses,
}

/// ROS time (see the module doc).
#[derive(Debug, Clone)]
pub struct RosClock {
    wall_offset: f64,
    samples: VecDeque<f64>,
    pose_offset: Option<f64>,
}

impl RosClock {
    /// A clock whose local time 0 is epoch wall time `wall_at_zero` (seconds).
    pub fn new(wall_at_zero: f64) -> RosClock { RosClock { wall_offset: wall_at_zero, samples: VecDeque::new(), pose_offset: None } }

    /// The epoch wall clock now, seconds (0 if the system clock is before 1970).
    pub fn wall_now() -> f64 { std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64()) }

    /// A pose stamped `stamp` (seconds; 0 = no stamp) was received at local time `t`.
    pub fn observe(&mut self, stamp: f64, t: f64) {
        if !(stamp.is_finite() && stamp > 0.0) {
            return;
        }
        if self.samples.len() == OFFSET_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(stamp - t);
        let mut v: Vec<f64> = self.samples.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        self.pose_offset = Some(v[v.len() / 2]);
    }

    /// Where the stamps come from now.
    pub fn source(&self) -> ClockSource { if self.pose_offset.is_some() { ClockSource::Poses } else { ClockSource::Wall } }

    /// ROS time (seconds) at local time `t`.
    pub fn ros(&self, t: f64) -> f64 { t + self.pose_offset.unwrap_or(self.wall_offset) }
}

fn stamp_ns(s: Stamp) -> i128 { s.secs as i128 * 1_000_000_000 + s.nsecs as i128 }

fn from_ns(ns: i128) -> Stamp { Stamp { secs: ns.div_euclid(1_000_000_000) as i64, nsecs: ns.rem_euclid(1_000_000_000) as u32 } }

/// Per-topic monotone stamps and ROS 1 sequence numbers.
#[derive(Debug, Clone, Default)]
pub struct Stamper {
    topics: HashMap<String, (u32, Stamp)>,
}

impl Stamper {
    /// The `seq` and stamp of the next message on `topic` at ROS time `ros_t` (seconds).
    pub fn next(&mut self, topic: &str, ros_t: f64) -> (u32, Stamp) {
        let want = Stamp::from_secs_f64(ros_t);
        let e = self.topics.entry(topic.to_string()).or_insert((0, Stamp { secs: -1, nsecs: 0 }));
        let stamp = if stamp_ns(want) > stamp_ns(e.1) { want } else { from_ns(stamp_ns(e.1) + 1) };
        *e = (e.0.wrapping_add(1), stamp);
        (e.0, stamp)
    }

    /// The last stamp sent on `topic`.
    pub fn last(&self, topic: &str) -> Option<Stamp> { self.topics.get(topic).map(|e| e.1) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_follows_the_poses_and_stamps_never_go_back() {
        let mut c = RosClock::new(1.7e9);
        assert_eq!(c.source(), ClockSource::Wall);
        assert!((c.ros(2.0) - (1.7e9 + 2.0)).abs() < 1e-6);
        c.observe(0.0, 1.0); // an unstamped pose changes nothing
        assert_eq!(c.source(), ClockSource::Wall);
        // Poses stamped by a clock 100 s ahead of local time, with latency jitter and one odd
        // stamp: the median offset ignores it.
        for k in 0..20 {
            let t = 1.0 + 0.01 * k as f64;
            c.observe(t + 100.0 - 0.001 * (k % 3) as f64, t);
        }
        c.observe(1e9, 1.3);
        assert_eq!(c.source(), ClockSource::Poses);
        assert!((c.ros(2.0) - 102.0).abs() < 0.003, "{}", c.ros(2.0));
        let mut s = Stamper::default();
        let (q1, a) = s.next("/c", 5.5);
        let (q2, b) = s.next("/c", 5.0); // earlier: held at +1 ns
        let (q3, d) = s.next("/c", 6.0);
        let (p1, _) = s.next("/p", 1.0);
        assert_eq!((q1, q2, q3, p1), (1, 2, 3, 1));
        assert_eq!(a, Stamp { secs: 5, nsecs: 500_000_000 });
        assert_eq!(b, Stamp { secs: 5, nsecs: 500_000_001 });
        assert_eq!(d, Stamp { secs: 6, nsecs: 0 });
        assert_eq!(s.last("/c"), Some(d));
    }
}
