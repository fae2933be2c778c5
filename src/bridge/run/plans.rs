//! Planning in a worker thread, and reading its plans into each car's reference.

use super::*;

impl Bridge<'_> {
    /// Send a planning request to the worker (if none is in flight and every car has been seen).
    pub(super) fn request_plan(&mut self) {
        if self.in_flight || !self.link.is_connected() || self.cars.iter().any(|c| c.obs.is_none()) {
            return;
        }
        let t = self.now();
        let timeout = self.cfg.pose_timeout_s;
        let vehicles: Vec<VehicleState> = self
            .cars
            .iter()
            .filter_map(|c| {
                let o = c.obs?;
                let fresh = c.last_pose.is_some_and(|lp| t - lp <= timeout);
                let speed = if fresh { o.speed } else { MetersPerSecond::ZERO };
                // Receding-horizon continuity: the planner refines from the previous reference's
                // speed and acceleration while the car follows it; otherwise from the
                // observation (the speed enters only the refinement's start state).
                let (speed, accel) = match (&c.guidance, c.safety.stop_cause()) {
                    (Guidance::Track(r), None) => {
                        let s = r.at(Seconds(t) - r.t0);
                        if (s.speed.0 - speed.0).abs() <= CONTINUITY_SPEED_TOL { (s.speed, s.accel) } else { (speed, MetersPerSecond2::ZERO) }
                    }
                    _ => (speed, MetersPerSecond2::ZERO),
                };
                Some(VehicleState {
                    id: c.id.clone(),
                    approach: c.cfg.approach,
                    position: o.pos,
                    heading: o.heading,
                    speed,
                    accel,
                    along: o.along,
                    route: c.route.clone(),
                    preference: c.cfg.preference(),
                    limits: c.limits,
                })
            })
            .collect();
        let req = PlanRequest { epoch: self.epoch, snapshot: Snapshot { time: Seconds(t), vehicles } };
        if self.plan_tx.send(req).is_ok() {
            self.in_flight = true;
        }
    }

    /// Take a finished plan from the worker, if any, and apply it (unless it predates the last
    /// connect or loss of the link).
    pub(super) fn take_plan(&mut self) {
        let Ok(out) = self.plan_rx.try_recv() else { return };
        self.in_flight = false;
        self.summary.plans += 1;
        self.plan_times.push(out.elapsed_s);
        self.summary.refined += out.refined;
        self.summary.grid_references += out.grid_references;
        if out.epoch != self.epoch {
            return;
        }
        let t = out.t;
        match out.result {
            Err(msg) => {
                self.summary.plan_failures += 1;
                for c in &mut self.cars {
                    c.guidance = Guidance::Failed(msg.clone());
                    c.guidance_t = t;
                }
                self.emit(Event::PlanFailed { t, error: msg });
            }
            Ok(gs) => {
                for (id, g) in gs {
                    if let Some(c) = self.cars.iter_mut().find(|c| c.id == id) {
                        if c.forced && matches!(g, Guidance::Track(_)) {
                            // Released by the deadlock breaker: keeps cruising out.
                            c.guidance_t = t;
                            continue;
                        }
                        c.forced = false;
                        if !matches!(c.guidance, Guidance::Track(_)) {
                            // Stand-still is counted from the first plan it follows.
                            c.still_since = c.still_since.max(t);
                        }
                        c.guidance = g;
                        c.guidance_t = t;
                    }
                }
                self.publish_paths(t);
            }
        }
    }

    pub(super) fn publish_paths(&mut self, t: f64) {
        for i in 0..self.cars.len() {
            let pts: Vec<(Point2, Radians)> = match &self.cars[i].guidance {
                Guidance::Track(r) => r.points_from(Seconds(0.0)),
                _ => continue,
            };
            let topic = self.cars[i].cfg.path_topic.clone();
            let (seq, stamp) = self.stamper.next(&topic, self.clock.ros(t));
            let fid = &self.cfg.frame.frame_id;
            let poses = pts
                .iter()
                .map(|&(p, h)| {
                    let (x, y, yaw) = self.cfg.frame.to_world(p, h);
                    PoseStamped::planar_msg(header(self.cfg.ros_version, 0, stamp, fid), x, y, yaw)
                })
                .collect();
            let msg = PathMsg { header: header(self.cfg.ros_version, seq, stamp, fid), poses };
            let op = Op::publish(&topic, &msg);
            let mut evs = std::mem::take(&mut self.link_events);
            // A failure here is reported through the link's Disconnected event.
            if self.link.send(&op, &mut evs).is_ok() {
                if let Some(r) = self.rec.as_mut() {
                    let _ = r.bag.write(&topic, stamp_ns(stamp), &BagMsg::Path(&msg));
                }
            }
            self.link_events = evs;
        }
    }
}

pub(super) struct PlanRequest {
    pub(super) epoch: u64,
    pub(super) snapshot: Snapshot,
}

pub(super) struct PlanOutcome {
    pub(super) epoch: u64,
    pub(super) t: f64,
    pub(super) result: Result<Vec<(VehicleId, Guidance)>, String>,
    pub(super) elapsed_s: f64,
    pub(super) refined: u64,
    pub(super) grid_references: u64,
}

/// The planning worker: owns the planner (which also refines), so that a slow cycle never
/// delays the watchdog and the commands of the control loop.
pub(super) struct PlanWorker {
    pub(super) planner: Planner,
    pub(super) max_speed: Vec<(VehicleId, MetersPerSecond)>,
    pub(super) dt: Seconds,
    pub(super) clock: WallClock,
}

impl PlanWorker {
    pub(super) fn compute(&mut self, req: PlanRequest) -> PlanOutcome {
        let t_begin = Instant::now();
        let t = req.snapshot.time.0;
        let (mut refined, mut grid_references) = (0, 0);
        let result = match self.planner.step(&req.snapshot, &self.clock) {
            Err(e) => Err(e.to_string()),
            Ok(plan) => {
                let step = self.planner.settings().step_s;
                let mut out = Vec::with_capacity(plan.vehicles.len());
                for (vp, vs) in plan.vehicles.iter().zip(&req.snapshot.vehicles) {
                    let max_v = self.max_speed.iter().find(|(id, _)| *id == vp.id).map_or(vs.limits.max_speed_mps, |x| x.1);
                    // The supervisor's reading of the plan (shared with the SUMO loop); the planner
                    // parks a car at the last cell of its grid path (the edge of the control
                    // zone), so from the last cells on it leaves along its route.
                    let reading = Reading { exit_cells: Some(EXIT_CELLS) };
                    let g = match read_plan(vp, None, vs.speed, vs.limits.max_speed_mps, reading) {
                        Motion::Cruise => Guidance::Cruise,
                        // The planner's motion along the route (`motion = "body"`: what the IM checked).
                        Motion::Body(m) => {
                            refined += 1;
                            Guidance::Track(Reference::from_motion(m, Seconds(t), self.dt, &vs.route))
                        }
                        // The planner's own refinement (from the snapshot's start state).
                        Motion::Refined(traj) => match Reference::from_refined(traj, Seconds(t), self.dt, &vs.route, vs.heading) {
                            Ok(reference) => {
                                refined += 1;
                                Guidance::Track(reference)
                            }
                            Err(e) => Guidance::Failed(format!("refinement: {e}")),
                        },
                        Motion::Grid => match &vp.path {
                            Some(path) => {
                                grid_references += 1;
                                Guidance::Track(Reference::from_grid(path, &vp.path_indices, vs.along, Seconds(t), step, self.dt, &vs.route, max_v))
                            }
                            None => Guidance::Failed("no grid path".into()),
                        },
                        // The planner gives the bridge no speed schedules (it runs the CE planner).
                        Motion::Schedule(_) => Guidance::Failed("speed schedules are not supported by the bridge".into()),
                        Motion::Hold(why) => Guidance::Failed(match &vp.status {
                            VehicleStatus::NoPath(r) => format!("{why}: {r}"),
                            _ => why.to_string(),
                        }),
                    };
                    out.push((vp.id.clone(), g));
                }
                Ok(out)
            }
        };
        PlanOutcome { epoch: req.epoch, t, result, elapsed_s: t_begin.elapsed().as_secs_f64(), refined, grid_references }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn worker(cfg: &LabConfig) -> PlanWorker {
        let planner = Planner::new(cfg.planner.clone(), cfg.geometry.clone()).unwrap().with_seed(cfg.seed);
        PlanWorker { planner, max_speed: vec![], dt: cfg.control_period(), clock: WallClock(Instant::now()) }
    }

    fn snapshot(cfg: &LabConfig, offsets: &[f64]) -> Snapshot {
        let vehicles = cfg
            .cars
            .iter()
            .zip(offsets)
            .map(|(c, &off)| {
                VehicleState::on_crossroad_route(c.vehicle_id(), &cfg.geometry, c.approach, c.turn, c.lane, Meters(off), MetersPerSecond(0.3), c.preference(), c.limits())
                    .unwrap()
            })
            .collect();
        Snapshot { time: Seconds(1.0), vehicles }
    }

    #[test]
    fn plan_worker_tracks_the_planners_refinement_and_reports_failures() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/lab/two-vehicle.toml");
        let cfg = LabConfig::load(&path).unwrap();
        let mut w = worker(&cfg);
        // Both cars in the control zone: each tracks a reference that starts where it stands
        // (the planner's refinement from the snapshot state), with heading and curvature.
        let snap = snapshot(&cfg, &[1.0, 1.2]);
        let out = w.compute(PlanRequest { epoch: 3, snapshot: snap.clone() });
        assert_eq!(out.epoch, 3);
        let gs = out.result.expect("plan");
        assert_eq!(gs.len(), 2);
        assert_eq!(out.refined + out.grid_references, 2, "both planned cars got a reference");
        for ((id, g), v) in gs.iter().zip(&snap.vehicles) {
            assert_eq!(*id, v.id);
            let Guidance::Track(r) = g else { panic!("{id}: not tracking") };
            assert_eq!(r.t0, Seconds(1.0));
            assert!(r.samples[0].pos.dist(v.position).0 < 1e-6, "{id}: reference starts at {:?}", r.samples[0].pos);
            assert!(r.samples.windows(2).all(|p| p[1].along.0 >= p[0].along.0 - 1e-3), "{id}: reference goes backwards");
        }
        // A snapshot the planner rejects (a non-finite speed) is a failed cycle: every car stops.
        let mut bad = snap;
        bad.vehicles[1].speed = MetersPerSecond(f64::NAN);
        let out = w.compute(PlanRequest { epoch: 4, snapshot: bad });
        assert!(out.result.is_err());
    }
}
