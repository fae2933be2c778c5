//! Metrics of continuous-traffic runs (scenarios with a `[flow]` section) from SUMO's tripinfo:
//! throughput, delay (`timeLoss`), insertion delay and stops over the measured vehicles, the
//! warm-up excluded. Pure: trips in, numbers out.

use crate::config::FlowSpec;
use crate::report::metrics::TripInfo;
use serde::{Deserialize, Serialize};

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// The metrics of one flow run (in `summary.json` as `flow`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowMetrics {
    /// Configured total demand, in vehicles per hour.
    pub demand_veh_h: f64,
    /// Start of the measurement window (the end of the warm-up), in seconds.
    pub window_start_s: f64,
    /// End of the measurement window (the end of the arrivals), in seconds.
    pub window_end_s: f64,
    /// Vehicles generated over the whole run.
    pub generated: usize,
    /// Measured vehicles: scheduled to depart inside the window.
    pub measured: usize,
    /// Measured vehicles that arrived (left the network).
    pub measured_arrived: usize,
    /// Vehicles (any) reaching the end of their route inside the window, per hour.
    pub throughput_veh_h: f64,
    /// Mean `timeLoss` of the measured vehicles, in seconds.
    pub delay_mean_s: Option<f64>,
    /// 95th percentile (nearest rank) of their `timeLoss`, in seconds.
    pub delay_p95_s: Option<f64>,
    /// Mean `departDelay` (insertion held back by a queue reaching the insertion point), in
    /// seconds; it is not part of `timeLoss`.
    pub depart_delay_mean_s: Option<f64>,
    /// Mean number of stops (`waitingCount`: times the speed fell below 0.1 m/s).
    pub stops_mean: Option<f64>,
    /// Largest number of vehicles inside the control zone at one time.
    pub max_in_zone: usize,
}

/// The nearest-rank `q` quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[k - 1])
}

fn mean(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

impl FlowMetrics {
    /// From the tripinfo of a run of `flow` with `generated` vehicles in total; `max_in_zone`
    /// comes from the controller. A vehicle is measured when its *scheduled* departure
    /// (`depart − departDelay`) lies in `[warmup_s, duration_s)`.
    pub fn from_trips(flow: &FlowSpec, trips: &[TripInfo], generated: usize, max_in_zone: usize) -> FlowMetrics {
        let (w0, w1) = (flow.warmup_s.0, flow.duration_s.0);
        let measured: Vec<&TripInfo> = trips
            .iter()
            .filter(|t| {
                let sched = t.depart_s - t.depart_delay_s;
                sched >= w0 - 1e-9 && sched < w1
            })
            .collect();
        let mut loss: Vec<f64> = measured.iter().map(|t| t.time_loss_s).collect();
        loss.sort_by(f64::total_cmp);
        let window = (w1 - w0).max(1e-9);
        let done = trips.iter().filter(|t| t.arrival_s >= w0 && t.arrival_s < w1).count();
        FlowMetrics {
            demand_veh_h: flow.total_vehicles_per_hour(),
            window_start_s: w0,
            window_end_s: w1,
            generated,
            measured: measured.len(),
            measured_arrived: measured.iter().filter(|t| t.arrival_s >= 0.0).count(),
            throughput_veh_h: done as f64 * 3600.0 / window,
            delay_mean_s: mean(loss.iter().copied()),
            delay_p95_s: quantile(&loss, 0.95),
            depart_delay_mean_s: mean(measured.iter().map(|t| t.depart_delay_s)),
            stops_mean: mean(measured.iter().map(|t| f64::from(t.waiting_count))),
            max_in_zone,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::units::{Meters, MetersPerSecond, Seconds};

    fn trip(id: &str, depart: f64, arrival: f64, loss: f64, dd: f64, stops: u32) -> TripInfo {
        TripInfo {
            id: id.into(),
            depart_s: depart,
            arrival_s: arrival,
            route_length_m: 200.0,
            waiting_count: stops,
            waiting_time_s: 0.0,
            time_loss_s: loss,
            depart_delay_s: dd,
        }
    }

    #[test]
    fn window_quantile_and_throughput() {
        let flow = FlowSpec {
            duration_s: Seconds(100.0),
            warmup_s: Seconds(10.0),
            min_headway_s: Seconds(1.0),
            start_offset_m: Meters(50.0),
            depart_speed_mps: MetersPerSecond(5.0),
            vtype: "car".into(),
            alpha: 0.0,
            beta: 1.0,
            approaches: vec![],
        };
        let trips = vec![
            trip("a", 5.0, 30.0, 100.0, 0.0, 9), // warm-up: not measured, but arrives in the window
            trip("b", 20.0, 40.0, 1.0, 0.0, 0),
            trip("c", 55.0, 80.0, 3.0, 5.0, 2), // scheduled at 50
            trip("d", 101.0, 130.0, 2.0, 2.0, 1), // scheduled at 99: measured, arrives after the window
        ];
        let m = FlowMetrics::from_trips(&flow, &trips, 4, 3);
        assert_eq!((m.measured, m.measured_arrived), (3, 3));
        assert!((m.delay_mean_s.unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(m.delay_p95_s, Some(3.0));
        assert!((m.depart_delay_mean_s.unwrap() - 7.0 / 3.0).abs() < 1e-12);
        assert!((m.stops_mean.unwrap() - 1.0).abs() < 1e-12);
        // a, b, c arrive in [10, 100): 3 in 90 s.
        assert!((m.throughput_veh_h - 120.0).abs() < 1e-9);
        assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.5), Some(2.0));
    }
}
