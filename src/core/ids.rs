//! Typed identifiers and grid cells.

use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A vehicle's identifier (SUMO's vehicle id, or the lab car's name). Cheap to clone.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct VehicleId(pub Arc<str>);

impl VehicleId {
    /// An id from any string.
    pub fn new(s: impl AsRef<str>) -> Self { Self(Arc::from(s.as_ref())) }
    /// The id as a string slice.
    pub fn as_str(&self) -> &str { &self.0 }
}

impl std::fmt::Display for VehicleId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { f.write_str(&self.0) }
}

impl From<&str> for VehicleId {
    fn from(s: &str) -> Self { Self::new(s) }
}

/// A cell of the spatial grid: column `x` (east) and row `y` (north), 0-based from the grid origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column index.
    pub x: i32,
    /// Row index.
    pub y: i32,
}

impl Cell {
    /// A cell from its column and row.
    #[inline]
    pub const fn new(x: i32, y: i32) -> Self { Self { x, y } }
    /// Manhattan distance in cells.
    #[inline]
    pub fn manhattan(self, o: Cell) -> u32 { self.x.abs_diff(o.x) + self.y.abs_diff(o.y) }
}

/// A cell of the spatial-temporal grid: spatial cell and time step `t` (0 = now).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct StCell {
    /// Column index.
    pub x: i32,
    /// Row index.
    pub y: i32,
    /// Time step index within the planning horizon.
    pub t: u32,
}

impl StCell {
    /// The space-time cell of `cell` at time step `t`.
    #[inline]
    pub const fn new(cell: Cell, t: u32) -> Self { Self { x: cell.x, y: cell.y, t } }
    /// The spatial part.
    #[inline]
    pub const fn cell(self) -> Cell { Cell { x: self.x, y: self.y } }
}
