//! Reading the link: connects and losses, poses through the gate, the e-stop; events and stops.

use super::*;

impl Bridge<'_> {
    pub(super) fn now(&self) -> f64 { self.start.elapsed().as_secs_f64() }

    /// Send a command to car `i` now (stamped, counted, recorded); `mode`/`cause` go to the CSV.
    pub(super) fn send_command(&mut self, i: usize, t: f64, cmd: Command, mode: &str, cause: &str) {
        if !self.link.is_connected() {
            return;
        }
        let topic = self.cars[i].cfg.command_topic.clone();
        let (seq, stamp) = self.stamper.next(&topic, self.clock.ros(t));
        let msg = command_msg(self.cfg, seq, stamp, cmd);
        let op = Op::publish(&topic, &msg);
        let mut evs = std::mem::take(&mut self.link_events);
        if self.link.send(&op, &mut evs).is_ok() {
            self.summary.commands_sent += 1;
            let c = &mut self.cars[i];
            c.last_cmd_speed = cmd.speed.0;
            c.cmd_pose_count = c.pose_count;
            if let Some(r) = self.rec.as_mut() {
                let _ = r.commands.write_record(csv_row(t, &c.cfg.id, &[cmd.speed.0, cmd.steer.0], &[mode, cause]));
                let _ = r.bag.write(&topic, stamp_ns(stamp), &BagMsg::Drive(&msg));
            }
        }
        self.link_events = evs;
    }

    /// A stop to every car (on every connect, before anything else, and at exit).
    pub(super) fn stop_all(&mut self, cause: &str) {
        let t = self.now();
        for i in 0..self.cars.len() {
            let steer = self.cars[i].last_steer;
            self.send_command(i, t, Command::stop(steer), "stop", cause);
        }
    }

    /// Forget every car's pose and plan (at a link change): a car drives again only on poses
    /// received on the new connection and a plan computed from them.
    pub(super) fn forget_poses_and_plans(&mut self) {
        self.epoch += 1;
        for c in &mut self.cars {
            c.guidance = Guidance::None;
            c.forced = false;
            c.obs = None;
            c.last_pose = None;
            c.anchor = None;
            c.still_along = Meters(f64::NAN);
        }
    }

    pub(super) fn emit(&mut self, e: Event) {
        if let Some(r) = self.rec.as_mut() {
            let t = match &e {
                Event::Connected { t, .. }
                | Event::Disconnected { t, .. }
                | Event::Stop { t, .. }
                | Event::Resume { t, .. }
                | Event::EStop { t, .. }
                | Event::PlanFailed { t, .. }
                | Event::DeadlockBreak { t, .. }
                | Event::PoseRejected { t, .. }
                | Event::PosesAccepted { t, .. }
                | Event::BadFrame { t, .. } => *t,
            };
            // Recording is best effort once running: a full disk must not stop the cars' control.
            let _ = r.events.write_record([format!("{t:.4}"), e.to_string()]);
        }
        if matches!(e, Event::Stop { .. }) {
            self.summary.stops += 1;
        }
        (self.on_event)(&e);
    }

    pub(super) fn transition(&mut self, i: usize, tr: Option<Transition>) {
        let t = self.now();
        let car = self.cars[i].cfg.id.clone();
        match tr {
            Some(Transition::Stopped(cause)) => self.emit(Event::Stop { t, car, cause }),
            Some(Transition::Resumed) => self.emit(Event::Resume { t, car }),
            None => {}
        }
    }

    pub(super) fn poll_link(&mut self) {
        let mut evs = std::mem::take(&mut self.link_events);
        self.link.poll(&mut evs);
        for ev in evs.drain(..) {
            let t = self.now();
            match ev {
                LinkEvent::Connected { attempt } => {
                    // A stop to every car before anything else; no pose or plan from before is
                    // used.
                    self.forget_poses_and_plans();
                    self.stop_all("connect");
                    self.summary.connects = attempt;
                    self.emit(Event::Connected { t, attempt });
                }
                LinkEvent::Disconnected { reason, was_up } => {
                    self.summary.last_link_error = Some(reason.clone());
                    self.emit(Event::Disconnected { t, reason, was_up });
                    if was_up {
                        self.forget_poses_and_plans();
                        for i in 0..self.cars.len() {
                            let tr = self.cars[i].safety.force(StopCause::LinkLost);
                            self.transition(i, tr);
                        }
                    }
                }
                LinkEvent::Frame(Op::Publish { topic, msg, .. }) => self.on_publish(t, &topic, &msg),
                LinkEvent::Frame(Op::Status { level, msg, .. }) if level == "error" || level == "warning" => {
                    self.emit(Event::BadFrame { t, detail: format!("server {level}: {msg}") })
                }
                LinkEvent::Frame(_) => {}
                LinkEvent::BadFrame(e) => self.emit(Event::BadFrame { t, detail: e.to_string() }),
            }
        }
        // Events of sends made while handling these (e.g. a loss while sending the connect
        // stops) wait in `link_events` for the next poll.
        evs.append(&mut self.link_events);
        self.link_events = evs;
    }

    pub(super) fn on_publish(&mut self, t: f64, topic: &str, msg: &serde_json::Value) {
        if topic == self.cfg.estop_topic {
            match BoolMsg::from_json(msg) {
                Ok(b) => {
                    if let Some(r) = self.rec.as_mut() {
                        let _ = r.bag.write(topic, stamp_ns(Stamp::from_secs_f64(self.clock.ros(t))), &BagMsg::Bool(&b));
                    }
                    if b.data != self.estop {
                        self.estop = b.data;
                        self.emit(Event::EStop { t, on: b.data });
                    }
                }
                Err(e) => self.emit(Event::BadFrame { t, detail: format!("{topic}: {e}") }),
            }
            return;
        }
        let Some(i) = self.cars.iter().position(|c| c.cfg.pose_topic == topic) else { return };
        let msg = PoseStamped::from_json(msg);
        if let (Some(r), Ok(m)) = (self.rec.as_mut(), &msg) {
            // The bag keeps every pose as received, rejected ones too.
            let _ = r.bag.write(topic, stamp_ns(Stamp::from_secs_f64(self.clock.ros(t))), &BagMsg::Pose(m));
        }
        let checked = msg.and_then(|m| m.planar().map(|p| (m.header.frame_id, p))).map_err(|e| PoseReject::Invalid(e.to_string())).and_then(|(frame_id, p)| {
            let (pos, heading) = self.cfg.frame.to_crossroad(p.x, p.y, p.yaw);
            let car = &self.cars[i];
            self.gate.check(&frame_id, pos, t, car.accepted, car.cfg.max_speed_mps).map(|()| (p, pos, heading))
        });
        let (pose, pos, heading) = match checked {
            Ok(x) => x,
            Err(reason) => {
                self.summary.poses_rejected += 1;
                let car = &mut self.cars[i];
                match car.rejecting.as_mut() {
                    Some(n) => *n += 1,
                    None => {
                        car.rejecting = Some(1);
                        self.summary.pose_reject_episodes += 1;
                        let car = car.cfg.id.clone();
                        self.emit(Event::PoseRejected { t, car, reason });
                    }
                }
                return;
            }
        };
        if let Some(rejected) = self.cars[i].rejecting.take() {
            let car = self.cars[i].cfg.id.clone();
            self.emit(Event::PosesAccepted { t, car, rejected });
        }
        self.clock.observe(pose.stamp, t);
        let car = &mut self.cars[i];
        car.accepted = Some((t, pos));
        car.pose_count += 1;
        let along = car.route.project(pos);
        let mut speed = car.obs.map_or(MetersPerSecond::ZERO, |o| o.speed);
        match car.anchor {
            Some((ta, pa)) if t - ta >= 0.05 => {
                let dt = t - ta;
                let (dx, dy) = (pos.x.0 - pa.x.0, pos.y.0 - pa.y.0);
                let fwd = dx * heading.0.cos() + dy * heading.0.sin();
                let raw = dx.hypot(dy) / dt * if fwd < 0.0 { -1.0 } else { 1.0 };
                speed = MetersPerSecond(0.5 * speed.0 + 0.5 * raw.max(0.0));
                car.anchor = Some((t, pos));
            }
            Some(_) => {}
            None => car.anchor = Some((t, pos)),
        }
        car.obs = Some(Observed { pos, heading, speed, along });
        car.last_pose = Some(t);
        if car.still_along.0.is_nan() || (along - car.still_along).0.abs() > STILL_DIST_M {
            car.still_along = along;
            car.still_since = t;
        }
        if let Some(r) = self.rec.as_mut() {
            let _ = r.poses.write_record(csv_row(t, &car.cfg.id, &[pos.x.0, pos.y.0, heading.0, speed.0, along.0], &[]));
        }
    }
}
