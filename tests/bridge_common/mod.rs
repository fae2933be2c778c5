//! Shared set-up of the bridge tests: a lab simulator on a free 127.0.0.1 port and the bridge
//! loop in a thread of the test process, both real (real sockets, real planner).
#![allow(dead_code)]

use ceim::bridge::config::LabConfig;
use ceim::bridge::labsim::{CarTruth, LabSim};
use ceim::bridge::run::{run, Event, RunOptions, RunSummary};
use ceim::core::geometry::crossroad_route;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub fn lab(name: &str) -> LabConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/lab").join(name);
    let mut cfg = LabConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    cfg.sim.port = 0;
    cfg
}

pub struct Running {
    pub sim: LabSim,
    pub cfg: LabConfig,
    pub stop: Arc<AtomicBool>,
    pub events: Arc<Mutex<Vec<Event>>>,
    pub handle: Option<JoinHandle<RunSummary>>,
}

pub fn start(mut cfg: LabConfig) -> Running {
    let sim = LabSim::start(&cfg).expect("labsim starts");
    cfg.rosbridge_url = sim.url();
    let stop = Arc::new(AtomicBool::new(false));
    let events = Arc::new(Mutex::new(Vec::new()));
    let ev2 = events.clone();
    let opts = RunOptions {
        record_dir: None,
        max_duration: Some(Duration::from_secs(90)),
        until_done: false,
        stop: stop.clone(),
        on_event: Box::new(move |e| ev2.lock().unwrap().push(e.clone())),
    };
    let c2 = cfg.clone();
    let handle = std::thread::spawn(move || run(&c2, opts).expect("bridge runs"));
    Running { sim, cfg, stop, events, handle: Some(handle) }
}

impl Running {
    pub fn finish(&mut self) -> RunSummary {
        self.stop.store(true, Ordering::SeqCst);
        self.handle.take().expect("not finished").join().expect("bridge thread")
    }
    pub fn events(&self) -> Vec<Event> { self.events.lock().unwrap().clone() }
    /// Along-route distance of each car's true centre.
    pub fn alongs(&self) -> Vec<f64> {
        let st = self.sim.states();
        self.cfg
            .cars
            .iter()
            .zip(&st)
            .map(|(c, s)| crossroad_route(&self.cfg.geometry, c.approach, c.turn, c.lane).unwrap().project(s.pos).0)
            .collect()
    }
    /// Along-route distance at which each car's rear has left the junction box.
    pub fn clear_of_box(&self) -> Vec<f64> {
        self.cfg
            .cars
            .iter()
            .map(|c| {
                let r = crossroad_route(&self.cfg.geometry, c.approach, c.turn, c.lane).unwrap();
                r.length().0 - self.cfg.geometry.arm_length_m.0 + 0.5 * c.length_m
            })
            .collect()
    }
    /// Wait until `f` holds (polling every 20 ms) or `timeout` passes; returns whether it held.
    pub fn wait_for(&self, timeout: Duration, mut f: impl FnMut(&Running) -> bool) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if f(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        f(self)
    }
    pub fn states(&self) -> Vec<CarTruth> { self.sim.states() }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
