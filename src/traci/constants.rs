//! TraCI protocol constants used by ceim (API version 22, SUMO 1.28).
//!
//! Values are taken from SUMO's protocol documentation and checked against the numbers in SUMO's
//! own Python client (`sumo/tools/traci/constants.py`, shipped with the `eclipse-sumo` wheel).
//! Only the constants the client uses are listed.

/// The TraCI API version this client speaks.
pub const TRACI_VERSION: i32 = 22;

// ---- commands -------------------------------------------------------------------------------
/// Command: get version.
pub const CMD_GETVERSION: u8 = 0x00;
/// Command: simulation step.
pub const CMD_SIMSTEP: u8 = 0x02;
/// Command: set client execution order.
pub const CMD_SETORDER: u8 = 0x03;
/// Command (vehicle set variable): slow down over a duration.
pub const CMD_SLOWDOWN: u8 = 0x14;
/// Command: close the connection (and end SUMO when it is the last client).
pub const CMD_CLOSE: u8 = 0x7F;

/// Get lane variable.
pub const CMD_GET_LANE_VARIABLE: u8 = 0xa3;
/// Response to get lane variable.
pub const RESPONSE_GET_LANE_VARIABLE: u8 = 0xb3;
/// Get vehicle variable.
pub const CMD_GET_VEHICLE_VARIABLE: u8 = 0xa4;
/// Response to get vehicle variable.
pub const RESPONSE_GET_VEHICLE_VARIABLE: u8 = 0xb4;
/// Set vehicle variable.
pub const CMD_SET_VEHICLE_VARIABLE: u8 = 0xc4;
/// Subscribe vehicle variables.
pub const CMD_SUBSCRIBE_VEHICLE_VARIABLE: u8 = 0xd4;
/// Subscription result for vehicle variables.
pub const RESPONSE_SUBSCRIBE_VEHICLE_VARIABLE: u8 = 0xe4;
/// Get route variable.
pub const CMD_GET_ROUTE_VARIABLE: u8 = 0xa6;
/// Response to get route variable.
pub const RESPONSE_GET_ROUTE_VARIABLE: u8 = 0xb6;
/// Get edge variable.
pub const CMD_GET_EDGE_VARIABLE: u8 = 0xaa;
/// Response to get edge variable.
pub const RESPONSE_GET_EDGE_VARIABLE: u8 = 0xba;
/// Get simulation variable.
pub const CMD_GET_SIM_VARIABLE: u8 = 0xab;
/// Response to get simulation variable.
pub const RESPONSE_GET_SIM_VARIABLE: u8 = 0xbb;
/// Subscribe simulation variables.
pub const CMD_SUBSCRIBE_SIM_VARIABLE: u8 = 0xdb;
/// Subscription result for simulation variables.
pub const RESPONSE_SUBSCRIBE_SIM_VARIABLE: u8 = 0xeb;

// ---- data types -----------------------------------------------------------------------------
/// Longitude/latitude position.
pub const POSITION_LON_LAT: u8 = 0x00;
/// 2-D position (x, y).
pub const POSITION_2D: u8 = 0x01;
/// Longitude/latitude/altitude position.
pub const POSITION_LON_LAT_ALT: u8 = 0x02;
/// 3-D position (x, y, z).
pub const POSITION_3D: u8 = 0x03;
/// Road-map position (edge id, offset, lane index).
pub const POSITION_ROADMAP: u8 = 0x04;
/// Polygon (shape): count (ubyte, or 0 followed by an int) and (x, y) pairs.
pub const TYPE_POLYGON: u8 = 0x06;
/// Unsigned byte.
pub const TYPE_UBYTE: u8 = 0x07;
/// Signed byte.
pub const TYPE_BYTE: u8 = 0x08;
/// 32-bit signed integer.
pub const TYPE_INTEGER: u8 = 0x09;
/// 64-bit float.
pub const TYPE_DOUBLE: u8 = 0x0B;
/// String (int length + UTF-8 bytes).
pub const TYPE_STRING: u8 = 0x0C;
/// List of strings.
pub const TYPE_STRINGLIST: u8 = 0x0E;
/// Compound (int count + typed items).
pub const TYPE_COMPOUND: u8 = 0x0F;
/// List of doubles.
pub const TYPE_DOUBLELIST: u8 = 0x10;
/// RGBA colour.
pub const TYPE_COLOR: u8 = 0x11;

// ---- status ---------------------------------------------------------------------------------
/// Status: command succeeded.
pub const RTYPE_OK: u8 = 0x00;
/// Status: command not implemented.
pub const RTYPE_NOTIMPLEMENTED: u8 = 0x01;
/// Status: command failed.
pub const RTYPE_ERR: u8 = 0xFF;

/// SUMO's "invalid" double (e.g. the lane position of a vehicle not on a lane).
pub const INVALID_DOUBLE_VALUE: f64 = -1073741824.0;

// ---- variables ------------------------------------------------------------------------------
/// Id list of a domain.
pub const TRACI_ID_LIST: u8 = 0x00;
/// Number of objects of a domain.
pub const ID_COUNT: u8 = 0x01;
/// Speed (m/s).
pub const VAR_SPEED: u8 = 0x40;
/// Maximum speed (m/s).
pub const VAR_MAXSPEED: u8 = 0x41;
/// Position (2-D, m).
pub const VAR_POSITION: u8 = 0x42;
/// Angle (degrees, navigational: clockwise from north).
pub const VAR_ANGLE: u8 = 0x43;
/// Length (m).
pub const VAR_LENGTH: u8 = 0x44;
/// Maximum acceleration (m/s²).
pub const VAR_ACCEL: u8 = 0x46;
/// Normal deceleration (m/s²).
pub const VAR_DECEL: u8 = 0x47;
/// Width (m).
pub const VAR_WIDTH: u8 = 0x4d;
/// Shape (polygon).
pub const VAR_SHAPE: u8 = 0x4e;
/// Vehicle type id.
pub const VAR_TYPE: u8 = 0x4f;
/// Edge (road) id.
pub const VAR_ROAD_ID: u8 = 0x50;
/// Lane id.
pub const VAR_LANE_ID: u8 = 0x51;
/// Lane index.
pub const VAR_LANE_INDEX: u8 = 0x52;
/// Route id.
pub const VAR_ROUTE_ID: u8 = 0x53;
/// Edges (of a route, or of a vehicle's route).
pub const VAR_EDGES: u8 = 0x54;
/// Position along the lane (m).
pub const VAR_LANEPOSITION: u8 = 0x56;
/// Index of the current edge in the route.
pub const VAR_ROUTE_INDEX: u8 = 0x69;
/// Acceleration (m/s²; set: compound of acceleration and duration).
pub const VAR_ACCELERATION: u8 = 0x72;
/// Emergency deceleration (m/s²).
pub const VAR_EMERGENCY_DECEL: u8 = 0x7b;
/// Speed mode bit field.
pub const VAR_SPEEDSETMODE: u8 = 0xb3;
/// Lane-change mode bit field.
pub const VAR_LANECHANGE_MODE: u8 = 0xb6;
/// Allowed speed on the current lane (m/s).
pub const VAR_ALLOWED_SPEED: u8 = 0xb7;
/// Lane's list of links (connections) — not decoded beyond the raw value.
pub const LANE_LINKS: u8 = 0x33;

/// Simulation time (s).
pub const VAR_TIME: u8 = 0x66;
/// Departed vehicle ids in the last step.
pub const VAR_DEPARTED_VEHICLES_IDS: u8 = 0x74;
/// Arrived vehicle ids in the last step.
pub const VAR_ARRIVED_VEHICLES_IDS: u8 = 0x7a;
/// Step length (s).
pub const VAR_DELTA_T: u8 = 0x7b;
/// Vehicles in the net or still to be inserted.
pub const VAR_MIN_EXPECTED_VEHICLES: u8 = 0x7d;
/// Number of vehicles involved in collisions in the last step.
pub const VAR_COLLIDING_VEHICLES_NUMBER: u8 = 0x80;
/// Ids of vehicles involved in collisions in the last step.
pub const VAR_COLLIDING_VEHICLES_IDS: u8 = 0x81;
/// Collisions of the last step (compound).
pub const VAR_COLLISIONS: u8 = 0x23;
