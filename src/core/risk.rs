//! Risk points (paper Sect. IV-A): one hash map from space-time cell `(x, y, t)` to its members
//! — the vehicles whose libraries pass through it, each with the indices of its trajectories
//! through the cell and its grid distance `d` to the cell.
//!
//! `d` (eq. 12) is measured **along the vehicle's own path**: the number of path cells from the
//! vehicle's current path index `l` to the risk cell (`d = j - l` for the risk cell at path index
//! `j`); 0 means the vehicle is in the cell now. A path visits a cell once, so `d` is the same for
//! all of a vehicle's trajectories through the cell.
//!
//! The build is linear in the total number of trajectory cells: each vehicle's trajectories are
//! first grouped by `(t, path index)` in a dense local table, then each distinct space-time cell
//! of the vehicle is merged into the global map once. A cell shared by two or more vehicles is a
//! risk point. [`RiskMap::to_ce_instance`] emits them sorted by `(t, x, y)` in either the paper's
//! product form (one risk point per cell, the `ce-instance/1` contract) or the pairwise form
//! (one risk point per pair of members, so that three-way cells are not understated).

use super::ce::{CeInstance, CeMember, CeRiskPoint, CeVehicle};
use super::ids::{Cell, StCell};
use super::settings::{Approach, RiskForm};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A small, deterministic, fast hasher for space-time cells (FxHash-style multiply-rotate).
#[derive(Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    #[inline]
    fn finish(&self) -> u64 { self.0 }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    #[inline]
    fn write_u32(&mut self, i: u32) { self.write_u64(i as u64) }
    #[inline]
    fn write_i32(&mut self, i: i32) { self.write_u64(i as u32 as u64) }
    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// The hash map type used for space-time cells.
pub type StMap<V> = HashMap<StCell, V, BuildHasherDefault<CellHasher>>;

/// One member of a space-time cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RiskMember {
    /// Index of the vehicle in the input order.
    pub vehicle: u32,
    /// Its trajectories through the cell (ascending).
    pub trajectories: Vec<u32>,
    /// Path cells from the vehicle's current index to this cell.
    pub d: u32,
}

/// One vehicle's library as the risk map sees it.
#[derive(Debug, Clone, Copy)]
pub struct LibraryCells<'a> {
    /// The vehicle's path.
    pub path: &'a [Cell],
    /// Its current path index `l`.
    pub l: usize,
    /// Absolute path indices, `horizon` per trajectory (a `TrajectoryLibrary::flat()`).
    pub indices: &'a [u32],
    /// Points per trajectory.
    pub horizon: usize,
}

/// One vehicle's library as body footprints ([`RiskMap::rebuild_footprints`]).
#[derive(Debug, Clone, Copy)]
pub struct LibraryFootprints<'a> {
    /// Footprints of its options (library trajectories first).
    pub foot: &'a crate::core::occupancy::Footprints,
    /// How many of the options are library trajectories.
    pub library: usize,
    /// Its current path index `l`.
    pub l: usize,
    /// Absolute path indices, `horizon` per trajectory (a `TrajectoryLibrary::flat()`).
    pub indices: &'a [u32],
    /// Points per trajectory.
    pub horizon: usize,
    /// The arm it comes from.
    pub approach: Approach,
}

/// The space-time occupancy of all libraries.
#[derive(Debug, Clone, Default)]
pub struct RiskMap {
    map: StMap<Vec<RiskMember>>,
    /// Per vehicle, its approach, when built from footprints: a cell whose members all come from
    /// one approach is then no risk point (vehicles on one lane follow each other by car
    /// following; the safety layer still keeps their bodies apart).
    approaches: Vec<Approach>,
    // Scratch: per (t, offset) trajectory lists of the vehicle being merged.
    scratch: Vec<Vec<u32>>,
}

impl RiskMap {
    /// Build the map of all vehicles' libraries.
    pub fn build(vehicles: &[LibraryCells<'_>]) -> RiskMap {
        let mut r = RiskMap::default();
        r.rebuild(vehicles);
        r
    }

    /// Rebuild in place, reusing allocations where possible.
    pub fn rebuild(&mut self, vehicles: &[LibraryCells<'_>]) {
        self.map.clear();
        self.approaches.clear();
        let total: usize = vehicles.iter().map(|v| v.horizon * (v.horizon + 1) / 2).sum();
        self.map.reserve(total);
        for (vi, v) in vehicles.iter().enumerate() {
            let n = v.horizon;
            if n == 0 || v.indices.is_empty() {
                continue;
            }
            // Dense table over (t, path index - lo); Alg. 1 gives width <= n.
            let lo = v.indices.iter().copied().min().unwrap_or(0) as usize;
            let hi = v.indices.iter().copied().max().unwrap_or(0) as usize;
            let width = hi - lo + 1;
            let need = n * width;
            if self.scratch.len() < need {
                self.scratch.resize_with(need, Vec::new);
            }
            for s in self.scratch.iter_mut().take(need) {
                s.clear();
            }
            for (k, tr) in v.indices.chunks_exact(n).enumerate() {
                for (t, &j) in tr.iter().enumerate() {
                    let off = j as usize - lo;
                    self.scratch[t * width + off].push(k as u32);
                }
            }
            for t in 0..n {
                for off in 0..width {
                    let list = &mut self.scratch[t * width + off];
                    if list.is_empty() {
                        continue;
                    }
                    let j = lo + off;
                    let Some(&cell) = v.path.get(j) else { continue };
                    let d = j.saturating_sub(v.l) as u32;
                    let members = self.map.entry(StCell::new(cell, t as u32)).or_default();
                    match members.last_mut() {
                        // A path that visits a cell twice (only possible for hand-made paths).
                        Some(m) if m.vehicle == vi as u32 => {
                            m.trajectories.extend_from_slice(list);
                            m.trajectories.sort_unstable();
                            m.trajectories.dedup();
                            m.d = m.d.min(d);
                        }
                        _ => members.push(RiskMember { vehicle: vi as u32, trajectories: std::mem::take(list), d }),
                    }
                }
            }
        }
    }

    /// Rebuild from body footprints (`motion = "body"`, [`crate::core::occupancy`]): a
    /// trajectory is a member of every space-time cell its body covers at that step; `d` is its
    /// grid point's distance `j_t - l` along its path (the smallest over its trajectories through
    /// the cell). Only the first `library` options of each vehicle enter (its fallback does not).
    pub fn rebuild_footprints(&mut self, vehicles: &[LibraryFootprints<'_>]) {
        self.map.clear();
        self.approaches.clear();
        self.approaches.extend(vehicles.iter().map(|v| v.approach));
        for (vi, v) in vehicles.iter().enumerate() {
            let n = v.horizon;
            if n == 0 {
                continue;
            }
            for k in 0..v.library {
                for t in 0..n {
                    let d = (v.indices[k * n + t] as usize).saturating_sub(v.l) as u32;
                    for &cell in v.foot.get(k, t) {
                        let members = self.map.entry(StCell::new(cell, t as u32)).or_default();
                        match members.last_mut() {
                            Some(m) if m.vehicle == vi as u32 => {
                                if m.trajectories.last() != Some(&(k as u32)) {
                                    m.trajectories.push(k as u32);
                                }
                                m.d = m.d.min(d);
                            }
                            _ => members.push(RiskMember { vehicle: vi as u32, trajectories: vec![k as u32], d }),
                        }
                    }
                }
            }
        }
    }

    /// All space-time cells with their members (any number of members).
    pub fn cells(&self) -> impl Iterator<Item = (&StCell, &[RiskMember])> + '_ {
        self.map.iter().map(|(k, v)| (k, v.as_slice()))
    }

    /// Members of one space-time cell.
    pub fn get(&self, c: StCell) -> Option<&[RiskMember]> { self.map.get(&c).map(|v| v.as_slice()) }

    /// The risk points (cells with two or more vehicles), sorted by `(t, x, y)`.
    pub fn risk_points(&self) -> Vec<(StCell, &[RiskMember])> {
        let mixed = |m: &[RiskMember]| {
            self.approaches.is_empty() || m.iter().any(|x| self.approaches.get(x.vehicle as usize) != self.approaches.get(m[0].vehicle as usize))
        };
        let mut v: Vec<(StCell, &[RiskMember])> =
            self.map.iter().filter(|(_, m)| m.len() >= 2 && mixed(m)).map(|(k, m)| (*k, m.as_slice())).collect();
        v.sort_unstable_by_key(|(k, _)| (k.t, k.x, k.y));
        v
    }

    /// The `ce-instance/1` of these risk points for `vehicles` (same order as the build input).
    pub fn to_ce_instance(&self, vehicles: Vec<CeVehicle>, epsilon: f64, d_tor: u32, form: RiskForm) -> CeInstance {
        let mut risk_points = Vec::new();
        for (c, members) in self.risk_points() {
            let cell = [c.x as i64, c.y as i64, c.t as i64];
            let conv = |m: &RiskMember| CeMember {
                vehicle: m.vehicle as usize,
                trajectories: m.trajectories.iter().map(|&k| k as usize).collect(),
                d: m.d,
            };
            match form {
                RiskForm::Product => risk_points.push(CeRiskPoint { cell, members: members.iter().map(conv).collect() }),
                RiskForm::Pairwise => {
                    for a in 0..members.len() {
                        for b in a + 1..members.len() {
                            risk_points.push(CeRiskPoint { cell, members: vec![conv(&members[a]), conv(&members[b])] });
                        }
                    }
                }
            }
        }
        CeInstance { format: "ce-instance/1".to_string(), epsilon, d_tor, vehicles, risk_points }
    }
}
