//! Driving the cars every control period: the footprint guard, the deadlock breaker, the watchdog and the commands.

use super::*;

impl Bridge<'_> {
    /// Whether a driving car's newest pose has just become older than the timeout (the
    /// control tick then runs at once instead of at the next period).
    pub(super) fn watchdog_due(&self) -> bool {
        let t = self.now();
        self.cars.iter().any(|c| c.safety.stop_cause().is_none() && c.last_pose.is_some_and(|lp| t - lp > self.cfg.pose_timeout_s))
    }

    /// The command the controller would give a car now (no safety override).
    pub(super) fn nominal(&self, i: usize, t: f64) -> Option<Command> {
        let c = &self.cars[i];
        let o = c.obs?;
        match &c.guidance {
            Guidance::Track(r) => Some(track(r, &c.route, &o, Seconds(t), &c.model, &self.cfg.control)),
            Guidance::Cruise => Some(cruise(&c.route, &o, MetersPerSecond(self.cfg.control.cruise_speed_mps), SLOW_ZONE, &c.model, &self.cfg.control)),
            _ => None,
        }
    }

    /// The cars with a pose, and the speed each is about to be commanded (0 if it is stopped
    /// for a reason other than a footprint conflict).
    pub(super) fn guard_speeds(&self, t: f64) -> (Vec<usize>, Vec<MetersPerSecond>) {
        let mut idx = Vec::new();
        let mut speeds = Vec::new();
        for (i, c) in self.cars.iter().enumerate() {
            if c.obs.is_none() {
                continue;
            }
            let speed = match c.safety.stop_cause() {
                Some(StopCause::Conflict(_)) | None => self.nominal(i, t).map_or(MetersPerSecond::ZERO, |m| m.speed),
                Some(_) => MetersPerSecond::ZERO,
            };
            idx.push(i);
            speeds.push(speed);
        }
        (idx, speeds)
    }

    pub(super) fn guard_cars<'s>(&'s self, idx: &[usize], speeds: &[MetersPerSecond]) -> Vec<GuardCar<'s>> {
        idx.iter()
            .zip(speeds)
            .filter_map(|(&i, &speed)| {
                let c = &self.cars[i];
                Some(GuardCar {
                    id: &c.id,
                    obs: c.obs?,
                    speed,
                    route: &c.route,
                    size: (Meters(c.cfg.length_m), Meters(c.cfg.width_m)),
                    box_entry: box_entry_along(&self.cfg.geometry),
                    box_exit: c.route.length() - self.cfg.geometry.arm_length_m,
                })
            })
            .collect()
    }

    /// The deadlock breaker (as the SUMO controller's, beyond the paper): the receding horizon
    /// can re-sample "wait first" for every car cycle after cycle, or the guard can hold the
    /// cars the plan lets go. When every car that follows a plan has stood still for
    /// [`STALL_PERIODS`] planning periods (and none is stopped for a safety cause other than a
    /// footprint conflict), the first of them in the shared right-of-way order whose drive along
    /// its route at cruise speed over [`BREAK_HORIZON_S`] is clear of every other car (those
    /// candidates standing, the rest as about to be commanded) is released: it cruises out
    /// instead of following the plan, until the plan lets it leave the grid; the guard still
    /// stops it if a conflict appears.
    pub(super) fn break_deadlock(&mut self, t: f64) {
        let period = self.cfg.planning_period().0;
        let cand: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                let c = &self.cars[i];
                c.obs.is_some() && !c.forced && !c.arrived && matches!(c.guidance, Guidance::Track(_))
            })
            .collect();
        if cand.is_empty() || t < self.next_break {
            return;
        }
        let stalled = cand.iter().all(|&i| {
            let c = &self.cars[i];
            matches!(c.safety.stop_cause(), None | Some(StopCause::Conflict(_))) && stall_due(Seconds(t - c.still_since), Seconds(period))
        });
        if !stalled {
            return;
        }
        self.next_break = t + STALL_PERIODS * period;
        let (idx, mut speeds) = self.guard_speeds(t);
        let mut standing = vec![false; idx.len()];
        for (k, i) in idx.iter().enumerate() {
            if cand.contains(i) {
                standing[k] = true;
                speeds[k] = MetersPerSecond::ZERO;
            }
        }
        let cruise_v = MetersPerSecond(self.cfg.control.cruise_speed_mps);
        let cars = self.guard_cars(&idx, &speeds);
        let released = release_first(&cars, &standing, cruise_v, Seconds(BREAK_HORIZON_S), Meters(GUARD_MARGIN_M)).map(|k| idx[k]);
        if let Some(i) = released {
            let c = &mut self.cars[i];
            c.forced = true;
            c.guidance = Guidance::Cruise;
            c.guidance_t = t;
            self.summary.deadlock_breaks += 1;
            let car = c.cfg.id.clone();
            self.emit(Event::DeadlockBreak { t, car });
        }
    }

    pub(super) fn control(&mut self, shutdown: bool) {
        let t = self.now();
        let period = self.cfg.planning_period().0;
        if !shutdown {
            self.break_deadlock(t);
        }
        // Footprint guard over the cars that have a pose.
        let (guard_idx, guard_speeds) = self.guard_speeds(t);
        let guard_cars = self.guard_cars(&guard_idx, &guard_speeds);
        let yields = footprint_guard(&guard_cars, Seconds(GUARD_HORIZON_S), Meters(GUARD_MARGIN_M));
        let mut conflict: Vec<Option<String>> = vec![None; self.cars.len()];
        for (k, y) in yields.iter().enumerate() {
            if let Some(o) = y {
                conflict[guard_idx[k]] = Some(self.cars[guard_idx[*o]].cfg.id.clone());
            }
        }
        for i in 0..self.cars.len() {
            let c = &self.cars[i];
            let pose_age = c.last_pose.map(|lp| Seconds(t - lp));
            let stale_plan = t - c.guidance_t > PLAN_STALE_PERIODS * period;
            let (planner_error, has_plan) = match &c.guidance {
                Guidance::None => (None, false),
                Guidance::Failed(e) => (Some(e.clone()), false),
                Guidance::Track(_) | Guidance::Cruise => (None, !stale_plan),
            };
            let route_done = c.arrived || c.obs.is_some_and(|o| (c.route.length() - o.along).0 < END_TOLERANCE);
            self.cars[i].arrived = route_done;
            let inputs = SafetyInputs {
                shutdown,
                link_up: self.link.is_connected(),
                estop: self.estop,
                pose_age,
                planner_error,
                has_plan,
                route_done,
                conflict: conflict[i].take(),
            };
            let decision = decide(&inputs, Seconds(self.cfg.pose_timeout_s));
            let held = |c: Option<&StopCause>| matches!(c, Some(cause) if !matches!(cause, StopCause::Conflict(_)));
            let was_held = held(self.cars[i].safety.stop_cause());
            let tr = self.cars[i].safety.update(decision);
            if was_held && !held(self.cars[i].safety.stop_cause()) {
                // Standing still for a safety stop (e-stop, pose timeout, ...) is no deadlock.
                self.cars[i].still_since = self.cars[i].still_since.max(t);
            }
            self.transition(i, tr);
            let c = &self.cars[i];
            if let (None, Guidance::Track(r), Some(o)) = (c.safety.stop_cause(), &c.guidance, c.obs) {
                let e = r.at(Seconds(t) - r.t0).pos.dist(o.pos).0;
                self.summary.max_tracking_error_m = self.summary.max_tracking_error_m.max(e);
            }
            let c = &self.cars[i];
            let mut cmd = match c.safety.stop_cause() {
                None => self.nominal(i, t).unwrap_or(Command::stop(c.last_steer)),
                Some(_) => Command::stop(c.last_steer),
            };
            if c.pose_count == c.cmd_pose_count && cmd.speed.0 > c.last_cmd_speed {
                // No pose since the previous command: what the controller sees has not changed
                // (the reference has moved on), so the speed must not rise.
                cmd.speed = MetersPerSecond(c.last_cmd_speed.max(0.0));
            }
            let mode = match (c.safety.stop_cause(), &c.guidance) {
                (Some(_), _) => "stop",
                (None, Guidance::Track(_)) => "track",
                (None, Guidance::Cruise) => "cruise",
                _ => "stop",
            };
            let cause = c.safety.stop_cause().map_or("", StopCause::kind);
            self.cars[i].last_steer = cmd.steer;
            self.send_command(i, t, cmd, mode, cause);
        }
    }
}
