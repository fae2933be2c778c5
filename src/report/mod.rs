//! What a run leaves behind and how it is judged: the metrics (d_min, t_total, brakes, body
//! overlaps, SUMO output parsing, continuous-traffic flow metrics), the output files
//! (`summary.json`, `vehicles.csv`, `plans.csv`, the refiner's QP dumps) and the figures.

pub mod flows;
pub mod metrics;
pub mod output;
pub mod plot;
pub mod plot_hist;
pub mod qp_dumps;
