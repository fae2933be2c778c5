//! First-come-first-served reservation (Dresner & Stone's AIM) on the planner's space-time grid.
//!
//! The IM keeps a reservation table in *absolute* time: each entry is one vehicle occupying one
//! grid cell over a time interval `[from, to]` (seconds). A trajectory of the library planned at
//! time `now` occupies its cell at step `t` at `now + t·step_s`; consecutive steps in one cell
//! merge into one interval. The current cell at `t = 0` is part of it: the cell a vehicle
//! occupies (perhaps longer than planned: SUMO may hold it back) stays reserved.
//!
//! Two entries of the same cell conflict when their intervals come closer than the planner's
//! safety rule allows (`core::sample`) plus a buffer: vehicles from different approaches may
//! not be in a cell within [`BUFFER_STEPS`] steps of each other (the swept rule is one step;
//! AIM pads reservations with a buffer); vehicles from the same approach may follow cell by
//! cell (gap < half a step is a conflict).
//!
//! Each cycle (receding horizon):
//! 1. vehicles that left are dropped with their entries; past entries are dropped; of each
//!    vehicle's previous grant only the *committed part* is kept: the entries starting before
//!    `now + step_s` (the cell it is entering within the next grid step cannot be given away);
//! 2. the planned vehicles are served in order: first those already inside the junction box
//!    (their passage is committed), then in arrival order (the first cycle at which each was in
//!    the grid = its control-zone entry; ties by id); each requests its fastest library
//!    trajectory (efficiency descending, then `p0`); the IM grants the first whose entries
//!    conflict with no other vehicle's entries (committed parts of everybody, and this cycle's
//!    grants of the vehicles served before it) and — AIM's rule — which, for a vehicle not yet in
//!    the box, either stays before the box or crosses it completely within the horizon (a
//!    vehicle is never let into the box without a reservation out of it: partial entries
//!    gridlock the box); failing that, it drives up to the box at one cell per step and waits at
//!    its edge (a trajectory outside the library, whose stays exceed `m`), failing that the
//!    slower library trajectories that stay before the box; if none is free the vehicle holds
//!    its current cell (granted anyway and counted as a hold: holding is what it physically
//!    does);
//! 3. the grants replace the vehicles' future entries.
//!
//! An earlier vehicle is therefore never displaced by a later one except by the later one's
//! committed next cell. Allocation happens once per grid step; in between the vehicles drive
//! their grants ([`Committed`]). Deterministic: no randomness at all.

use super::{assemble, choice, fill_choice, Committed, GridStage, MethodDiagnostics, MethodPlan, Method, SpeedSchedule};
use crate::core::ids::{Cell, VehicleId};
use crate::core::planner::{PlannerError, Snapshot, StageClock};
use crate::core::sample::{find_conflicts, SafetyReport, SampleKind, SampleVehicle};
use crate::core::settings::{Approach, CrossroadGeometry, PlannerSettings};
use crate::core::units::Seconds;
use std::collections::HashMap;

/// One reservation: `vehicle` occupies `cell` during `[from, to]` (simulation seconds).
#[derive(Debug, Clone, PartialEq)]
pub struct Reservation {
    /// The vehicle.
    pub vehicle: VehicleId,
    /// Its approach (the swept rule applies across approaches).
    pub approach: Approach,
    /// The cell.
    pub cell: Cell,
    /// Start of the occupation.
    pub from: Seconds,
    /// End of the occupation.
    pub to: Seconds,
    /// A padding entry (a neighbouring path cell the car's body may cover): checked against
    /// crossing vehicles only.
    pub pad: bool,
}

/// Time buffer between crossing vehicles in one cell, in grid steps: the planner's swept rule
/// (1) plus one step of buffer, as AIM pads reservations: at lab scale a car is as long as a
/// cell and on a left-turn arc its body covers the neighbouring cells, so one step apart is
/// not enough in continuous space.
pub const BUFFER_STEPS: f64 = 2.0;

/// Whether two reservations conflict (see the module doc); `step` is the grid step.
pub fn reservations_conflict(a: &Reservation, b: &Reservation, step: Seconds) -> bool {
    if a.cell != b.cell || a.vehicle == b.vehicle || (a.approach == b.approach && (a.pad || b.pad)) {
        return false;
    }
    let gap = a.from.0.max(b.from.0) - a.to.0.min(b.to.0);
    if a.approach == b.approach {
        gap < 0.5 * step.0
    } else {
        gap <= BUFFER_STEPS * step.0 * (1.0 + 1e-9)
    }
}

/// The entries of a trajectory's cells planned at `now` (its current cell included: a vehicle
/// that is slower than planned is still there).
pub fn entries_of(vehicle: &VehicleId, approach: Approach, cells: &[Cell], now: Seconds, step: Seconds) -> Vec<Reservation> {
    let mut out: Vec<Reservation> = Vec::new();
    for (t, &c) in cells.iter().enumerate() {
        let at = Seconds(now.0 + t as f64 * step.0);
        match out.last_mut() {
            Some(r) if r.cell == c => r.to = at,
            _ => out.push(Reservation { vehicle: vehicle.clone(), approach, cell: c, from: at, to: at, pad: false }),
        }
    }
    out
}

/// The entries of a trajectory given as path indices on `path`: its cells (as [`entries_of`])
/// and, as padding, the previous and next path cell at each step — at lab scale a car is a
/// cell long, so half of it is in a neighbouring cell, and on a left-turn arc its body crosses
/// cells diagonally.
pub fn padded_entries(vehicle: &VehicleId, approach: Approach, path: &[Cell], indices: &[u32], now: Seconds, step: Seconds) -> Vec<Reservation> {
    let cells: Vec<Cell> = indices.iter().map(|&ix| path[ix as usize]).collect();
    let mut out = entries_of(vehicle, approach, &cells, now, step);
    for d in [-1i64, 1] {
        let nb: Vec<Cell> = indices.iter().map(|&ix| path[(ix as i64 + d).clamp(0, path.len() as i64 - 1) as usize]).collect();
        out.extend(entries_of(vehicle, approach, &nb, now, step).into_iter().map(|mut r| {
            r.pad = true;
            r
        }));
    }
    out
}

/// The FCFS reservation manager (see the module doc).
pub struct Fcfs {
    stage: GridStage,
    arrivals: HashMap<VehicleId, Seconds>,
    table: Vec<Reservation>,
    cycle: u64,
    /// Time of the last allocation and each vehicle's granted trajectory.
    commit: Option<(Seconds, HashMap<VehicleId, Committed>)>,
}

impl Fcfs {
    /// A manager for a crossroad (validates the settings like `Planner::new`).
    pub fn new(settings: PlannerSettings, geometry: CrossroadGeometry) -> Result<Fcfs, PlannerError> {
        Ok(Fcfs { stage: GridStage::new(settings, geometry)?, arrivals: HashMap::new(), table: Vec::new(), cycle: 0, commit: None })
    }

    /// The current reservation table.
    pub fn reservations(&self) -> &[Reservation] { &self.table }

    /// The arrival (control-zone entry) time recorded for a vehicle.
    pub fn arrival(&self, id: &VehicleId) -> Option<Seconds> { self.arrivals.get(id).copied() }
}

impl Method for Fcfs {
    fn name(&self) -> &'static str { "fcfs" }
    fn settings(&self) -> &PlannerSettings { self.stage.settings() }

    fn step(&mut self, snapshot: &Snapshot, clock: &dyn StageClock) -> Result<MethodPlan, PlannerError> {
        let t_start = clock.now();
        let (mut out, planned) = self.stage.prepare(snapshot)?;
        let t_lib = clock.now();
        let now = snapshot.time;
        let step = self.stage.settings().step_s;
        for pv in &planned {
            self.arrivals.entry(snapshot.vehicles[pv.index].id.clone()).or_insert(now);
        }
        let present: std::collections::HashSet<&VehicleId> = snapshot.vehicles.iter().map(|v| &v.id).collect();
        self.arrivals.retain(|id, _| present.contains(id));
        // Allocate at every grid step (or when a vehicle without a grant appears); in between
        // the vehicles drive their grants.
        let fresh = match &self.commit {
            Some((t, c)) => now.0 - t.0 >= step.0 - 1e-6 || planned.iter().any(|p| !c.contains_key(&snapshot.vehicles[p.index].id)),
            None => true,
        };
        if !fresh {
            let t_decide = clock.now();
            let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
            if let Some((t_plan, commits)) = &self.commit {
                for pv in &planned {
                    let v = &snapshot.vehicles[pv.index];
                    let Some(c) = commits.get(&v.id) else { continue };
                    let vp = &mut out[pv.index];
                    vp.sample_kind = Some(c.kind);
                    vp.p = super::one_hot(pv.lib.len(), None);
                    vp.path_indices = c.indices.clone();
                    vp.trajectory = c.indices.iter().map(|&ix| c.path.cells()[ix as usize]).collect();
                    speeds[pv.index] = Some(c.schedule(now.0 - t_plan.0, v.along, v.limits.max_speed_mps, self.stage.settings()));
                }
            }
            self.stage.refine(snapshot, &mut out, &planned);
            let safety = SafetyReport { enabled: true, ..SafetyReport::default() };
            let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
            self.cycle += 1;
            return Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics::default() });
        }
        // 1. Keep the committed parts of the previous grants of vehicles still planned.
        let planned_ids: std::collections::HashSet<&VehicleId> = planned.iter().map(|p| &snapshot.vehicles[p.index].id).collect();
        self.table.retain(|r| planned_ids.contains(&r.vehicle) && r.to.0 >= now.0 - step.0 && r.from.0 < now.0 + step.0 - 1e-9);
        // 2. Serve: vehicles in the box first, then in arrival order.
        let h = self.stage.geometry().half_box().0;
        let grid = self.stage.grid();
        let boxes: Vec<Option<(usize, usize)>> = planned
            .iter()
            .map(|pv| {
                let inside: Vec<usize> = pv
                    .path
                    .cells()
                    .iter()
                    .enumerate()
                    .filter(|(_, &c)| {
                        let p = grid.cell_center(c);
                        p.x.0.abs() < h && p.y.0.abs() < h
                    })
                    .map(|(j, _)| j)
                    .collect();
                Some((*inside.first()?, *inside.last()?))
            })
            .collect();
        let in_box = |j: usize| boxes[j].is_some_and(|(a, b)| planned[j].l >= a && planned[j].l <= b);
        let mut order: Vec<usize> = (0..planned.len()).collect();
        order.sort_by(|&a, &b| {
            let (va, vb) = (&snapshot.vehicles[planned[a].index], &snapshot.vehicles[planned[b].index]);
            let (ta, tb) = (self.arrivals[&va.id], self.arrivals[&vb.id]);
            in_box(b).cmp(&in_box(a)).then(ta.0.total_cmp(&tb.0)).then_with(|| va.id.cmp(&vb.id))
        });
        let mut grants: Vec<Reservation> = Vec::new();
        let mut choices = vec![choice(None, SampleKind::Hold); planned.len()];
        let mut denied_first = 0u32;
        let mut approaches: Vec<Option<Vec<u32>>> = vec![None; planned.len()];
        for j in order {
            let pv = &planned[j];
            let v = &snapshot.vehicles[pv.index];
            let allowed = |k: usize| {
                let tr = pv.lib.trajectory(k);
                match boxes[j] {
                    Some((first, last)) if !in_box(j) => {
                        let end = tr[tr.len() - 1] as usize;
                        end > last || end < first
                    }
                    _ => true,
                }
            };
            let free = |ix: &[u32]| {
                let mine = padded_entries(&v.id, v.approach, pv.path.cells(), ix, now, step);
                !mine.iter().any(|e| self.table.iter().chain(grants.iter()).any(|r| reservations_conflict(e, r, step)))
            };
            // Candidates: library trajectories that cross the box (or, inside it, any), fastest
            // first; then driving up to the box at one cell per step and waiting there (outside
            // the library: its stays are longer than m); then library trajectories that stay
            // before the box; then holding the current cell.
            let n = pv.lib.horizon();
            let order = pv.fastest_first();
            let stays_before = |k: usize| boxes[j].is_some_and(|(first, _)| (pv.lib.trajectory(k)[n - 1] as usize) < first);
            let approach: Option<Vec<u32>> = match boxes[j] {
                Some((first, _)) if !in_box(j) && pv.l + 1 < first => Some((0..n).map(|t| (pv.l + t).min(first - 1) as u32).collect()),
                _ => None,
            };
            let mut pick: Option<(usize, Option<usize>)> = None;
            for (rank, &k) in order.iter().enumerate() {
                if allowed(k) && !stays_before(k) && free(pv.lib.trajectory(k)) {
                    pick = Some((rank, Some(k)));
                    break;
                }
            }
            let mut use_approach = false;
            if pick.is_none() {
                if let Some(a) = &approach {
                    if free(a) {
                        use_approach = true;
                    }
                }
            }
            if pick.is_none() && !use_approach {
                for (rank, &k) in order.iter().enumerate() {
                    if allowed(k) && stays_before(k) && free(pv.lib.trajectory(k)) {
                        pick = Some((rank, Some(k)));
                        break;
                    }
                }
            }
            let c = match pick {
                Some((0, k)) => choice(k, SampleKind::Sampled),
                Some((_, k)) => {
                    denied_first += 1;
                    choice(k, SampleKind::Override)
                }
                None => {
                    denied_first += 1;
                    choice(None, SampleKind::Hold)
                }
            };
            choices[j] = c;
            let ix: Vec<u32> = match (&approach, use_approach, c.trajectory) {
                (Some(a), true, _) => {
                    approaches[j] = Some(a.clone());
                    a.clone()
                }
                (_, _, Some(k)) => pv.lib.trajectory(k).to_vec(),
                (_, _, None) => vec![pv.l as u32; n],
            };
            grants.extend(padded_entries(&v.id, v.approach, pv.path.cells(), &ix, now, step));
        }
        // 3. Grants replace the future entries.
        self.table.extend(grants);

        let views: Vec<SampleVehicle<'_>> = planned.iter().map(|p| p.view(&snapshot.vehicles[p.index], &p.prefs.p0)).collect();
        let executed = find_conflicts(&views, &choices).len() as u32;
        let holds = choices.iter().filter(|c| c.kind == SampleKind::Hold).count() as u32;
        let overrides = choices.iter().filter(|c| c.kind == SampleKind::Override).count() as u32;
        let mut unavoidable = 0;
        for a in 0..planned.len() {
            for b in a + 1..planned.len() {
                if planned[a].cells[0] == planned[b].cells[0] {
                    unavoidable += 1;
                }
            }
        }
        let mut commits = HashMap::new();
        let mut speeds: Vec<Option<SpeedSchedule>> = vec![None; out.len()];
        for ((pv, c), a) in planned.iter().zip(&choices).zip(&approaches) {
            fill_choice(&mut out[pv.index], pv, *c);
            if let Some(a) = a {
                out[pv.index].path_indices = a.clone();
                out[pv.index].trajectory = a.iter().map(|&ix| pv.path.cells()[ix as usize]).collect();
            }
            let v = &snapshot.vehicles[pv.index];
            let cm = Committed { along: v.along, path: pv.path.clone(), indices: out[pv.index].path_indices.clone(), trajectory: c.trajectory, kind: c.kind };
            speeds[pv.index] = Some(cm.schedule(0.0, v.along, v.limits.max_speed_mps, self.stage.settings()));
            commits.insert(v.id.clone(), cm);
        }
        self.commit = Some((now, commits));
        let safety = SafetyReport {
            enabled: true,
            initial_conflicts: denied_first,
            redraw_rounds: 0,
            changed_vehicles: overrides + holds,
            overrides,
            holds,
            final_conflicts: executed,
            unavoidable,
        };
        let t_decide = clock.now();
        self.stage.refine(snapshot, &mut out, &planned);
        let plan = assemble(self.stage.settings(), snapshot, self.cycle, out, safety, t_start, t_lib, t_decide, clock);
        self.cycle += 1;
        Ok(MethodPlan { plan, speeds, diagnostics: MethodDiagnostics { executed_conflicts: executed, holds, fallbacks: 0 } })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testutil::{snapshot, vehicle, FakeClock};
    use super::*;
    use crate::core::settings::Turn;

    fn fcfs() -> Fcfs { Fcfs::new(PlannerSettings::default(), CrossroadGeometry::default()).unwrap() }

    #[test]
    fn swept_and_same_cell_rules() {
        let id = |s: &str| VehicleId::new(s);
        let r = |v: &str, a, t0: f64, t1: f64| Reservation { vehicle: id(v), approach: a, cell: Cell::new(3, 3), from: Seconds(t0), to: Seconds(t1), pad: false };
        let st = Seconds(0.6);
        // Crossing vehicles one step apart: swept conflict; two: buffer; three steps apart: free.
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 1.2, 1.2), st));
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 1.8, 1.8), st));
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::South, 2.4, 2.4), st));
        // Followers on one approach may be one step apart, not in the same step.
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("b", Approach::West, 1.2, 1.2), st));
        assert!(reservations_conflict(&r("a", Approach::West, 0.6, 1.2), &r("b", Approach::West, 1.2, 1.8), st));
        // A vehicle never conflicts with itself.
        assert!(!reservations_conflict(&r("a", Approach::West, 0.6, 0.6), &r("a", Approach::South, 0.6, 0.6), st));
    }

    #[test]
    fn earlier_arrival_gets_its_fastest_trajectory_later_one_yields() {
        // The paper's two-vehicle conflict: both fastest trajectories meet in the box.
        let mut f = fcfs();
        let s = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let mp = f.step(&s, &FakeClock).unwrap();
        let (w, so) = (&mp.plan.vehicles[0], &mp.plan.vehicles[1]);
        // Same arrival time: tie broken by id, "s" < "w": s goes first with its fastest.
        assert_eq!(so.sample_kind, Some(SampleKind::Sampled));
        assert_eq!(so.chosen, Some(0));
        assert_ne!(w.chosen, Some(0), "w must not get its fastest trajectory");
        // Both granted trajectories are refined like the planner's.
        assert!(w.refinement.is_some() && so.refinement.is_some(), "{:?} {:?}", w.refine_error, so.refine_error);
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
        // Reservations exist and are conflict-free pairwise.
        let t = f.reservations();
        assert!(!t.is_empty());
        for a in t {
            for b in t {
                assert!(!reservations_conflict(a, b, Seconds(0.6)), "{a:?} {b:?}");
            }
        }
        // 0.2 s later (within the grid step): both drive their grants.
        let s2 = snapshot(0.2, vec![vehicle("w", Approach::West, Turn::Straight, 0.35, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.65, 0.5)]);
        let mp2 = f.step(&s2, &FakeClock).unwrap();
        assert_eq!(mp2.plan.vehicles[1].path_indices, mp.plan.vehicles[1].path_indices);
        assert_eq!(mp2.plan.vehicles[0].path_indices, mp.plan.vehicles[0].path_indices);
        assert!(mp2.speeds.iter().all(|s| s.is_some()));
        // Next grid step: s keeps priority (arrived as early, smaller id) and its fastest one.
        let s3 = snapshot(0.6, vec![vehicle("w", Approach::West, Turn::Straight, 0.15, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.45, 0.5)]);
        let mp3 = f.step(&s3, &FakeClock).unwrap();
        assert_eq!(mp3.plan.vehicles[1].chosen, Some(0));
        assert_eq!(mp3.diagnostics.executed_conflicts, 0);
    }

    #[test]
    fn arrival_order_beats_id_order() {
        let mut f = fcfs();
        // Only w is in the grid at t = 0 (s is outside the control zone).
        let s0 = snapshot(0.0, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 3.0, 0.5)]);
        let mp = f.step(&s0, &FakeClock).unwrap();
        assert_eq!(mp.plan.vehicles[1].status, crate::core::planner::VehicleStatus::NotYetInGrid);
        assert_eq!(f.arrival(&VehicleId::new("w")), Some(Seconds(0.0)));
        let s1 = snapshot(0.2, vec![vehicle("w", Approach::West, Turn::Straight, 0.45, 0.5), vehicle("s", Approach::South, Turn::Straight, 0.75, 0.5)]);
        let mp = f.step(&s1, &FakeClock).unwrap();
        // w arrived first: it keeps its fastest trajectory although "s" < "w".
        assert_eq!(mp.plan.vehicles[0].chosen, Some(0));
        assert_ne!(mp.plan.vehicles[1].chosen, Some(0));
        assert_eq!(mp.diagnostics.executed_conflicts, 0);
    }

    #[test]
    fn four_crossing_vehicles_get_conflict_free_grants() {
        let mut f = fcfs();
        let s = snapshot(
            0.0,
            vec![
                vehicle("n", Approach::North, Turn::Straight, 0.45, 0.5),
                vehicle("e", Approach::East, Turn::Straight, 0.45, 0.5),
                vehicle("s", Approach::South, Turn::Straight, 0.45, 0.5),
                vehicle("w", Approach::West, Turn::Left, 0.45, 0.5),
            ],
        );
        let mp = f.step(&s, &FakeClock).unwrap();
        assert_eq!(mp.diagnostics.executed_conflicts, 0, "{:?}", mp.plan.safety);
        assert!(mp.plan.safety.initial_conflicts >= 1, "some request must have been denied");
        // The first served (smallest id at equal arrival: "e") got its fastest trajectory.
        assert_eq!(mp.plan.vehicles[1].chosen, Some(0));
    }
}
