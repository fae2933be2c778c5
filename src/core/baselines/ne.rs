//! Nash equilibrium without a correlating device: every vehicle solves the trajectory game on its
//! own and drives its own part of *its* equilibrium. A stand-in for the paper's Algames (an
//! augmented-Lagrangian generalized-NE solver for continuous trajectories in Julia, which cannot
//! run here): same idea — each vehicle computes an open-loop equilibrium from its own initial
//! guess, no communication — on the planner's discrete game.
//!
//! # The game (the CE problem's, with pure strategies)
//! Players: the planned vehicles. Strategies of vehicle `i`: its Alg. 1 library. Utility of `i`
//! playing trajectory `a` against the others' `b_j`:
//!
//! `U_i(a, b) = V_i(a) − W · Σ_j c_ij(a, b_j)`,
//!
//! with `V_i = −(alpha·A + beta·P)` its MNL utility (eq. 5, the log of its `p0` up to a constant;
//! the entropy term of the CE constraint vanishes for pure strategies), `W` the collision weight
//! ([`NeSettings::collision_weight`], larger than any efficiency difference) and `c_ij = 1` when
//! the two trajectories conflict (same cell or swept rule of `core::sample`) at a cell farther
//! than `d_tor` path cells from `i`, `0` otherwise — the CE constraint's eq. 9 reading: a vehicle
//! within `d_tor` of a risk point expects to pass first and does not count the risk.
//!
//! # What each vehicle computes
//! Vehicle `i` starts from its own initial guess, made from what it observes without
//! communication: itself on its most preferred trajectory (largest `p0`), every other vehicle on
//! the library trajectory closest to driving on at its observed speed (constant velocity,
//! [`constant_velocity_guess`]). It runs iterated best response in the common player order
//! (snapshot order), round after round; a player changes only for a strictly better trajectory
//! (ties: larger `p0`, then smaller index); it stops after a round without change (a pure NE of
//! the game) or after [`NeSettings::max_rounds`] (not converged: counted as a fallback, the last
//! profile is used). It then drives its own component.
//!
//! The vehicles re-solve their games at every grid step (`step_s`) and drive their equilibrium
//! trajectory in between (an explicit speed schedule towards the trajectory's cells, from the
//! commitment time). Re-solving at the 5 Hz planning rate instead would replay a trajectory
//! that starts with a one-step stay forever (the first grid step never elapses): a frozen
//! robot that is an artefact of replanning faster than the grid, not of the game.
//!
//! While every vehicle drives as it prefers, all guesses coincide and all vehicles compute the
//! same equilibrium. Once one slows down (it yields, or stands), the others' guesses of it
//! differ from its own plan, and the vehicles can settle on *different* equilibria — each one
//! believing the other will wait, both go (a conflict); and two vehicles near a shared cell
//! (within `d_tor`, so neither counts the risk) both go in any equilibrium. [`MethodDiagnostics::executed_conflicts`] counts the conflicting
//! pairs of the joint profile actually executed; nothing resolves them — that is the paper's
//! argument for a correlating device.

use super::{assemble, choice, fill_choice, Committed, GridStage, Method, MethodDiagnostics, MethodPlan, Prepared, SpeedSchedule};
use crate::core::ids::VehicleId;
use crate::core::units::Seconds;
use std::collections::HashMap;
use crate::core::planner::{PlannerError, Snapshot, StageClock, VehicleState};
use crate::core::sample::{find_conflicts, pair_conflict, Choice, SafetyReport, SampleKind, SampleVehicle};
use crate::core::settings::{CrossroadGeometry, InvalidSetting, PlannerSettings};

/// Parameters of the NE baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeSettings {
    /// Cost of one counted conflict, in the units of the MNL utility (cells of efficiency at the
    /// paper's `beta = 1`); default 10 (> `N − 1`, the largest efficiency difference).
    pub collision_weight: f64,
    /// Best-response rounds before giving up (dimensionless).
    pub max_rounds: u32,
}

impl Default for NeSettings {
    fn default() -> Self { Self { collision_weight: 10.0, max_rounds: 50 } }
}

/// The NE baseline (see the module doc).
pub struct NashPlanner {
    stage: GridStage,
    ne: NeSettings,
    cycle: u64,
    /// Time of the last equilibrium computation and each vehicle's committed trajectory.
    commit: Option<(Seconds, HashMap<VehicleId, Committed>)>,
}

/// The result of one vehicle's own equilibrium computation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Equilibrium {
    /// Library index per player.
    pub profile: Vec<usize>,
    /// Rounds used.
    pub rounds: u32,
    /// Whether a round ended without change.
    pub converged: bool,
}

/// The pure trajectory game of one cycle: `V` per player and trajectory, and the pairwise costs.
#[derive(Debug, Clone)]
pub struct Game {
    /// `V_i(a)`.
    pub utility: Vec<Vec<f64>>,
    /// `p0` (tie-breaking).
    pub p0: Vec<Vec<f64>>,
    /// `cost[i][j][a * k_j + b]` = `W · c_ij(a, b)` (empty for `i == j`).
    pub cost: Vec<Vec<Vec<f64>>>,
}

impl Game {
    /// The game of the prepared vehicles (see the module doc).
    pub fn new(planned: &[Prepared], states: &[&VehicleState], views: &[SampleVehicle<'_>], d_tor: u32, w: f64) -> Game {
        let n = planned.len();
        let utility: Vec<Vec<f64>> = planned
            .iter()
            .zip(states)
            .map(|(p, v)| p.prefs.comfort.iter().zip(&p.prefs.cost).map(|(a, c)| -(v.preference.alpha * a + v.preference.beta * c)).collect())
            .collect();
        let p0 = planned.iter().map(|p| p.prefs.p0.clone()).collect();
        let mut cost = vec![vec![Vec::new(); n]; n];
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    continue;
                }
                let (ki, kj) = (planned[i].lib.len(), planned[j].lib.len());
                let mut m = vec![0.0; ki * kj];
                for a in 0..ki {
                    for b in 0..kj {
                        let ca = Choice { trajectory: Some(a), kind: SampleKind::Sampled };
                        let cb = Choice { trajectory: Some(b), kind: SampleKind::Sampled };
                        if let Some(c) = pair_conflict(&views[i], ca, &views[j], cb, (i, j)) {
                            if c.d.0 > d_tor {
                                m[a * kj + b] = w;
                            }
                        }
                    }
                }
                cost[i][j] = m;
            }
        }
        Game { utility, p0, cost }
    }

    /// Utility of player `i` playing `a` against `profile`.
    pub fn payoff(&self, i: usize, a: usize, profile: &[usize]) -> f64 {
        let mut u = self.utility[i][a];
        for (j, &b) in profile.iter().enumerate() {
            if j != i {
                let kj = self.utility[j].len();
                u -= self.cost[i][j][a * kj + b];
            }
        }
        u
    }

    /// Player `i`'s most preferred trajectory (largest `p0`, then smallest index).
    pub fn preferred(&self, i: usize) -> usize {
        let p = &self.p0[i];
        (0..p.len()).fold(0, |best, k| if p[k] > p[best] { k } else { best })
    }

    /// Iterated best response from `start`, players updating in `order` (see the module doc).
    pub fn best_response(&self, start: Vec<usize>, order: &[usize], max_rounds: u32) -> Equilibrium {
        let mut profile = start;
        let mut rounds = 0;
        while rounds < max_rounds {
            rounds += 1;
            let mut changed = false;
            for &i in order {
                let cur = self.payoff(i, profile[i], &profile);
                let mut best = (profile[i], cur);
                for a in 0..self.utility[i].len() {
                    let u = self.payoff(i, a, &profile);
                    let better = u > best.1 + 1e-12;
                    let tie_pref = (u - best.1).abs() <= 1e-12 && best.0 != profile[i] && self.p0[i][a] > self.p0[i][best.0];
                    if better || tie_pref {
                        best = (a, u);
                    }
                }
                if best.1 > cur + 1e-12 {
                    profile[i] = best.0;
                    changed = true;
                }
            }
            if !changed {
                return Equilibrium { profile, rounds, converged: true };
            }
        }
        Equilibrium { profile, rounds, converged: false }
    }

    /// Whether `profile` is a pure NE (no player gains by deviating alone).
    pub fn is_equilibrium(&self, profile: &[usize]) -> bool {
        (0..profile.len()).all(|i| {
            let cur = self.payoff(i, profile[i], profile);
            (0..self.utility[i].len()).all(|a| self.payoff(i, a, profile) <= cur + 1e-12)
        })
    }

    /// Vehicle `me`'s own equilibrium: from its guess of the others (`guess`, one trajectory
    /// per player; its own entry is replaced by its preferred trajectory), best responses in
    /// player order.
    pub fn own_equilibrium(&self, me: usize, guess: &[usize], max_rounds: u32) -> Equilibrium {
        let mut start = guess.to_vec();
        start[me] = self.preferred(me);
        let order: Vec<usize> = (0..start.len()).collect();
        self.best_response(start, &order, max_rounds)
    }
}

/// The library trajectory closest to driving on at the vehicle's observed speed (constant
/// velocity): advance `speed · (N−1)·step_s / cell` cells over the horizon; ties: larger `p0`.
pub fn constant_velocity_guess(pv: &Prepared, v: &VehicleState, settings: &PlannerSettings) -> usize {
    let n = pv.lib.horizon().max(1);
    let want = v.speed.0.max(0.0) * (n - 1) as f64 * settings.step_s.0 / settings.cell_size_m.0;
    let p = &pv.prefs.p0;
    let mut best = 0;
    let mut best_err = f64::INFINITY;
    for (k, tr) in pv.lib.iter().enumerate() {
        let adv = (tr[tr.len() - 1] - tr[0]) as f64;
        let err = (adv - want).abs();
        if err < best_err - 1e-9 || ((err - best_err).abs() <= 1e-9 && p[k] > p[best]) {
            best = k;
            best_err = err;
        }
    }
    best
}

impl NashPlanner {
    /// The baseline with default [`NeSettings`].
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<NashPlanner, PlannerError> {
        Self::with_settings(settings, geometry, NeSettings::default())
    }

    /// The baseline with explicit NE parameters.
    pub fn with_settings(settings: PlannerSettings, geometry: CrossroadGeometry, ne: NeSettings) -> Result<NashPlanner, PlannerError> {
        if !(ne.collision_weight.is_finite() && ne.collision_weight > 0.0) {
            return Err(InvalidSetting::new("ne.collision_weight", "must be > 0").into());
        }
        if ne.max_rounds == 0 {
            return Err(InvalidSetting::new("ne.max_rounds", "must be >= 1").into());
        }
        Ok(NashPlanner { stage: GridStage::new(settings, geometry)?, ne, cycle: 0, commit: None })
    }
}

impl Method for NashPlanner {
    fn name(&self) -> &'static str { "ne" }
    fn settings(&self) -> &PlannerSettings { self.stage.settings() }

    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let t_start = clock.now();
        let (mut out, planned) = self.stage.prepare(snapshot)?;
        let t_lib = clock.now();
        let now = snapshot.time;
        let step = self.stage.settings().step_s;
        let ids: Vec<&VehicleId> = planned.iter().map(|p| &snapshot.vehicles[p.index].id).collect();
        // Re-solve at every grid step, or when a planned vehicle has no commitment yet.
        let fresh = match &self.commit {
            Some((t, c)) => now.0 - t.0 >= step.0 - 1e-6 || ids.iter().any(|id| !c.contains_key(*id)),
            None => true,
        };
        let mut fallbacks = 0;
        let mut executed = 0;
        if fresh {
            let states: Vec<&VehicleState> = planned.iter().map(|p| &snapshot.vehicles[p.index]).collect();
            let views: Vec<SampleVehicle<'_>> = planned.iter().zip(&states).map(|(p, v)| p.view(v, &p.prefs.p0)).collect();
            let game = Game::new(&planned, &states, &views, self.stage.settings().d_tor, self.ne.collision_weight);
            let guess: Vec<usize> = planned.iter().zip(&states).map(|(p, v)| constant_velocity_guess(p, v, self.stage.settings())).collect();
            let mut choices: Vec<Choice> = Vec::with_capacity(planned.len());
            for me in 0..planned.len() {
                let eq = game.own_equilibrium(me, &guess, self.ne.max_rounds);
                if !eq.converged {
                    fallbacks += 1;
                }
                let mine = eq.profile[me];
                let kind = if mine == game.preferred(me) { SampleKind::Sampled } else { SampleKind::Override };
                choices.push(choice(Some(mine), kind));
            }
            executed = find_conflicts(&views, &choices).len() as u32;
            drop(views);
            let mut c = HashMap::new();
            for (pv, ch) in planned.iter().zip(&choices) {
                let v = &snapshot.vehicles[pv.index];
                let k = ch.trajectory.unwrap_or(0);
                c.insert(v.id.clone(), Committed { along: v.along, path: pv.path.clone(), indices: pv.lib.trajectory(k).to_vec(), trajectory: ch.trajectory, kind: ch.kind });
            }
            self.commit = Some((now, c));
        }
        let t_decide = clock.now();
        let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
        let mut changed = 0;
        if let Some((t_plan, commits)) = &self.commit {
            for pv in &planned {
                let v = &snapshot.vehicles[pv.index];
                let Some(c) = commits.get(&v.id) else { continue };
                let vp = &mut out[pv.index];
                if fresh {
                    fill_choice(vp, pv, choice(c.trajectory, c.kind));
                } else {
                    // Between grid steps: the committed trajectory (absolute path indices); its
                    // library index referred to the library of the commitment time.
                    vp.chosen = None;
                    vp.sample_kind = Some(c.kind);
                    vp.p = super::one_hot(pv.lib.len(), None);
                    vp.path_indices = c.indices.clone();
                    vp.trajectory = c.indices.iter().map(|&ix| c.path.cells()[ix as usize]).collect();
                }
                if c.kind == SampleKind::Override {
                    changed += 1;
                }
                speeds[pv.index] = Some(c.schedule(now.0 - t_plan.0, v.along, v.limits.max_speed_mps, self.stage.settings()));
            }
        }
        self.stage.refine(snapshot, &mut out, &planned);
        let safety = SafetyReport {
            enabled: false,
            initial_conflicts: executed,
            redraw_rounds: 0,
            changed_vehicles: changed,
            overrides: 0,
            holds: 0,
            final_conflicts: executed,
            unavoidable: 0,
        };
        let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
        self.cycle += 1;
        Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics { executed_conflicts: executed, holds: 0, fallbacks } })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{snapshot, vehicle, FakeClock};
    use super::*;
    use crate::core::settings::{Approach, Turn};

    fn ne() -> NashPlanner { NashPlanner::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap() }

    fn game_of(s: &Snapshot) -> (Game, usize) {
        let mut st = GridStage::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap();
        let (_, planned) = st.prepare(s).unwrap();
        let states: Vec<&VehicleState> = planned.iter().map(|p| &s.vehicles[p.index]).collect();
        let views: Vec<SampleVehicle<'_>> = planned.iter().zip(&states).map(|(p, v)| p.view(v, &p.prefs.p0)).collect();
        let n = planned.len();
        (Game::new(&planned, &states, &views, 2, 10.0), n)
    }

    fn guesses(s: &Snapshot) -> Vec<usize> {
        let mut st = GridStage::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap();
        let (_, planned) = st.prepare(s).unwrap();
        planned.iter().map(|p| constant_velocity_guess(p, &s.vehicles[p.index], &PlannerSettings::default())).collect()
    }

    #[test]
    fn own_equilibria_are_nash_equilibria() {
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.0), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let (g, n) = game_of(&s);
        assert_eq!(n, 2);
        let guess = guesses(&s);
        for me in 0..n {
            let eq = g.own_equilibrium(me, &guess, 50);
            assert!(eq.converged);
            assert!(g.is_equilibrium(&eq.profile), "vehicle {me}: {:?}", eq.profile);
        }
    }

    #[test]
    fn constant_velocity_guess_matches_speed() {
        // 0.5 m/s = one 0.3 m cell per 0.6 s step: the fastest trajectory; standing: the slowest.
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.0)]);
        let g = guesses(&s);
        assert_eq!(g[0], 0);
        let mut st = GridStage::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap();
        let (_, planned) = st.prepare(&s).unwrap();
        let adv = |k: usize| { let t = planned[1].lib.trajectory(k); t[t.len() - 1] - t[0] };
        assert!((0..planned[1].lib.len()).all(|k| adv(k) >= adv(g[1])));
    }

    #[test]
    fn vehicles_driving_as_preferred_agree_on_one_equilibrium() {
        // Both at one cell per step, 3.5 cells before the box: every guess is the preferred
        // profile, so both compute the same equilibrium: exactly one yields, no conflict.
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 1.05, 0.5), vehicle("s", Approach::South, Turn::Straight, 1.05, 0.5)]);
        let (g, _) = game_of(&s);
        let guess = guesses(&s);
        assert_eq!(g.own_equilibrium(0, &guess, 50).profile, g.own_equilibrium(1, &guess, 50).profile);
        let mut p = ne();
        let mp = p.step(&s, &FakeClock).unwrap();
        let fast = mp.plan.vehicles.iter().filter(|v| v.chosen == Some(0)).count();
        assert_eq!(fast, 1, "{:?}", mp.plan.vehicles.iter().map(|v| v.chosen).collect::<Vec<_>>());
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
    }

    #[test]
    fn standing_vehicles_each_expect_the_other_to_wait() {
        // Both stand 3.5 cells before the box. Each guesses the other keeps standing and itself
        // drives its preferred trajectory: both equilibria let "itself" go first, so both go and
        // the executed profile conflicts (counted, not resolved).
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 1.05, 0.0), vehicle("s", Approach::South, Turn::Straight, 1.05, 0.0)]);
        let (g, _) = game_of(&s);
        let guess = guesses(&s);
        let (e0, e1) = (g.own_equilibrium(0, &guess, 50), g.own_equilibrium(1, &guess, 50));
        assert_ne!(e0.profile, e1.profile);
        let mut p = ne();
        let mp = p.step(&s, &FakeClock).unwrap();
        assert!(mp.diagnostics.executed_conflicts >= 1, "{:?}", mp.plan.vehicles.iter().map(|v| v.chosen).collect::<Vec<_>>());
    }

    #[test]
    fn near_vehicles_both_go_and_the_conflict_is_counted() {
        // Both one cell from the box: the shared cells are within d_tor of both, so neither
        // counts the risk; both drive their fastest trajectories and the executed profile
        // conflicts. The conflict is reported, not resolved.
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.15, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.15, 0.5)]);
        let mut p = ne();
        let mp = p.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.plan.vehicles[0].chosen, Some(0));
        assert_eq!(mp.plan.vehicles[1].chosen, Some(0));
        assert_eq!(mp.diagnostics.executed_conflicts, 1);
        assert_eq!(mp.plan.safety.final_conflicts, 1);
    }

    #[test]
    fn near_goes_far_yields_consistently() {
        // w one cell before the box (near), s far: the unique equilibrium lets w pass.
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.15, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let mut p = ne();
        let mp = p.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.plan.vehicles[0].chosen, Some(0));
        assert_ne!(mp.plan.vehicles[1].chosen, Some(0));
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
    }
}
