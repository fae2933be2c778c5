//! The values the client hands out: its own plain types (ids, positions, f64 in SI units as SUMO
//! reports them), so `traci` depends on nothing else of the crate; `sumo::cosim` converts them
//! into the planner's units at the boundary.

use super::constants as c;
use super::error::CommandError;
use std::sync::Arc;

/// A SUMO vehicle id. Interned by the decoder: cloning one is a reference-count increment.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct VehicleId(pub Arc<str>);

impl VehicleId {
    /// An id from any string.
    pub fn new(s: impl AsRef<str>) -> Self {
        Self(Arc::from(s.as_ref()))
    }
    /// The id as a string slice.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for VehicleId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A point in SUMO's network frame, m (x east, y north).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Position {
    /// East, m.
    pub x: f64,
    /// North, m.
    pub y: f64,
}

/// A vehicle variable that can be subscribed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VehVar {
    /// Position (centre of the front bumper, SUMO's convention), m.
    Position,
    /// Speed, m/s.
    Speed,
    /// Heading angle.
    Angle,
    /// Current lane id.
    LaneId,
    /// Position along the current lane, m.
    LanePosition,
    /// Current edge id.
    RoadId,
    /// Acceleration, m/s².
    Acceleration,
    /// Index of the current edge in the route.
    RouteIndex,
    /// Index of the current lane on its edge.
    LaneIndex,
}

impl VehVar {
    /// Every variable, in the order of [`VehicleState`]'s fields.
    pub const ALL: [VehVar; 9] = [
        VehVar::Position,
        VehVar::Speed,
        VehVar::Angle,
        VehVar::LaneId,
        VehVar::LanePosition,
        VehVar::RoadId,
        VehVar::Acceleration,
        VehVar::RouteIndex,
        VehVar::LaneIndex,
    ];

    /// The TraCI variable id.
    pub fn id(self) -> u8 {
        match self {
            VehVar::Position => c::VAR_POSITION,
            VehVar::Speed => c::VAR_SPEED,
            VehVar::Angle => c::VAR_ANGLE,
            VehVar::LaneId => c::VAR_LANE_ID,
            VehVar::LanePosition => c::VAR_LANEPOSITION,
            VehVar::RoadId => c::VAR_ROAD_ID,
            VehVar::Acceleration => c::VAR_ACCELERATION,
            VehVar::RouteIndex => c::VAR_ROUTE_INDEX,
            VehVar::LaneIndex => c::VAR_LANE_INDEX,
        }
    }
}

/// The subscribed state of one vehicle after a step; fields not subscribed are `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleState {
    /// Vehicle id.
    pub id: VehicleId,
    /// Position (front bumper centre), world frame.
    pub position: Option<Position>,
    /// Speed, m/s.
    pub speed: Option<f64>,
    /// SUMO's heading converted to radians: navigational convention, clockwise from north
    /// (0 = north, π/2 = east; `sumo::cosim` turns it into the planner's math heading).
    pub angle: Option<f64>,
    /// Lane id (`":C_…"` for a lane inside the junction).
    pub lane_id: Option<Arc<str>>,
    /// Position along the lane from its start, m.
    pub lane_position: Option<f64>,
    /// Edge id.
    pub road_id: Option<Arc<str>>,
    /// Acceleration, m/s².
    pub acceleration: Option<f64>,
    /// Index of the current edge in the route (internal edges count as the previous edge).
    pub route_index: Option<i32>,
    /// Index of the lane on its edge.
    pub lane_index: Option<i32>,
}

impl VehicleState {
    /// A state with only the id set.
    pub fn new(id: VehicleId) -> Self {
        Self {
            id,
            position: None,
            speed: None,
            angle: None,
            lane_id: None,
            lane_position: None,
            road_id: None,
            acceleration: None,
            route_index: None,
            lane_index: None,
        }
    }
}

/// What one simulation step reported.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepResult {
    /// Simulation time after the step, s.
    pub time: f64,
    /// Vehicles that entered the network in this step.
    pub departed: Vec<VehicleId>,
    /// Vehicles that left the network in this step (their subscriptions are gone).
    pub arrived: Vec<VehicleId>,
    /// Vehicles involved in a collision in this step (SUMO's collision check).
    pub colliding: Vec<VehicleId>,
    /// Vehicles in the network plus those still waiting to be inserted; 0 means the scenario
    /// is over (SUMO ignores `--end` under TraCI: stop on 0 and close).
    pub min_expected: i32,
    /// States of every subscribed vehicle still in the network, in SUMO's order followed by
    /// vehicles auto-subscribed in this step.
    pub vehicles: Vec<VehicleState>,
    /// Queued commands SUMO refused (e.g. setSpeed for a vehicle that has just left).
    pub command_errors: Vec<CommandError>,
}

impl StepResult {
    /// The state of vehicle `id`, if it is subscribed and still in the network.
    pub fn vehicle(&self, id: &VehicleId) -> Option<&VehicleState> {
        self.vehicles.iter().find(|v| v.id == *id)
    }
}

/// One collision reported by `simulation.getCollisions`.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The vehicle that caused the collision.
    pub collider: VehicleId,
    /// The vehicle that was hit.
    pub victim: VehicleId,
    /// Collider's vehicle type.
    pub collider_type: String,
    /// Victim's vehicle type.
    pub victim_type: String,
    /// Collider's speed, m/s.
    pub collider_speed: f64,
    /// Victim's speed, m/s.
    pub victim_speed: f64,
    /// SUMO's collision type (e.g. "collision", "junction", "frontal", "side").
    pub kind: String,
    /// Lane where it happened.
    pub lane: String,
    /// Position on the lane, m.
    pub pos: f64,
}

/// One outgoing connection of a lane (`lane.getLinks`).
#[derive(Debug, Clone, PartialEq)]
pub struct LaneLink {
    /// The lane reached after the junction.
    pub to_lane: String,
    /// The internal (junction) lane on the way, empty when none.
    pub via_lane: String,
    /// Whether the link has priority.
    pub has_priority: bool,
    /// Whether it is open.
    pub is_open: bool,
    /// Whether it has an approaching foe.
    pub has_foe: bool,
    /// Link state letter (e.g. "M" major, "m" minor).
    pub state: String,
    /// Direction letter ("s" straight, "l" left, "r" right, "t" turnaround).
    pub direction: String,
    /// Length of the link, m.
    pub length: f64,
}
