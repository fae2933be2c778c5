//! The client's getters: one round trip each, after any queued commands.

use super::constants as c;
use super::client::Client;
use super::decode::{as_f64, as_i32, as_string, as_string_list, parse_links, read_collisions, unexpected};
use super::error::TraciError;
use super::proto::Value;
use super::types::{Collision, LaneLink, Position, VehicleId};

// One method per TraCI variable: the methods repeat in shape by design (each names its variable and unit in the public API).
impl Client {
    fn veh(&mut self, var: u8, id: &VehicleId) -> Result<Value, TraciError> {
        self.get(c::CMD_GET_VEHICLE_VARIABLE, var, id.as_str())
    }
    fn veh_f64(&mut self, var: u8, id: &VehicleId) -> Result<f64, TraciError> {
        let v = self.veh(var, id)?;
        as_f64(v, var, id.as_str())
    }
    fn veh_string(&mut self, var: u8, id: &VehicleId) -> Result<String, TraciError> {
        let v = self.veh(var, id)?;
        as_string(v, var, id.as_str())
    }

    /// Ids of the vehicles in the network.
    pub fn vehicle_ids(&mut self) -> Result<Vec<VehicleId>, TraciError> {
        let v = self.get(c::CMD_GET_VEHICLE_VARIABLE, c::TRACI_ID_LIST, "")?;
        Ok(as_string_list(v, c::TRACI_ID_LIST, "")?.iter().map(VehicleId::new).collect())
    }
    /// Speed of a vehicle.
    pub fn vehicle_speed(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_SPEED, id)
    }
    /// Position (front bumper centre) of a vehicle.
    pub fn vehicle_position(&mut self, id: &VehicleId) -> Result<Position, TraciError> {
        match self.veh(c::VAR_POSITION, id)? {
            Value::Pos2D(x, y) => Ok(Position { x, y }),
            v => Err(unexpected(c::VAR_POSITION, id.as_str(), "2-D position", &v)),
        }
    }
    /// Heading of a vehicle (SUMO's navigational angle in radians, see [`VehicleState::angle`]).
    pub fn vehicle_angle(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_ANGLE, id).map(f64::to_radians)
    }
    /// Lane id of a vehicle.
    pub fn vehicle_lane_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_LANE_ID, id)
    }
    /// Position of a vehicle along its lane.
    pub fn vehicle_lane_position(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_LANEPOSITION, id)
    }
    /// Edge id of a vehicle.
    pub fn vehicle_road_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_ROAD_ID, id)
    }
    /// Acceleration of a vehicle.
    pub fn vehicle_acceleration(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_ACCELERATION, id)
    }
    /// Length of a vehicle.
    pub fn vehicle_length(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_LENGTH, id)
    }
    /// Width of a vehicle.
    pub fn vehicle_width(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_WIDTH, id)
    }
    /// Maximum speed of a vehicle.
    pub fn vehicle_max_speed(&mut self, id: &VehicleId) -> Result<f64, TraciError> {
        self.veh_f64(c::VAR_MAXSPEED, id)
    }
    /// Speed mode bit field of a vehicle.
    pub fn vehicle_speed_mode(&mut self, id: &VehicleId) -> Result<i32, TraciError> {
        let v = self.veh(c::VAR_SPEEDSETMODE, id)?;
        as_i32(v, c::VAR_SPEEDSETMODE, id.as_str())
    }
    /// Route id of a vehicle.
    pub fn vehicle_route_id(&mut self, id: &VehicleId) -> Result<String, TraciError> {
        self.veh_string(c::VAR_ROUTE_ID, id)
    }
    /// Edges of a vehicle's route.
    pub fn vehicle_route(&mut self, id: &VehicleId) -> Result<Vec<String>, TraciError> {
        let v = self.veh(c::VAR_EDGES, id)?;
        as_string_list(v, c::VAR_EDGES, id.as_str())
    }
    /// Index of the vehicle's current edge in its route.
    pub fn vehicle_route_index(&mut self, id: &VehicleId) -> Result<i32, TraciError> {
        let v = self.veh(c::VAR_ROUTE_INDEX, id)?;
        as_i32(v, c::VAR_ROUTE_INDEX, id.as_str())
    }

    /// Edges of route `route_id`.
    pub fn route_edges(&mut self, route_id: &str) -> Result<Vec<String>, TraciError> {
        let v = self.get(c::CMD_GET_ROUTE_VARIABLE, c::VAR_EDGES, route_id)?;
        as_string_list(v, c::VAR_EDGES, route_id)
    }
    /// Shape (centre line) of a lane.
    pub fn lane_shape(&mut self, lane_id: &str) -> Result<Vec<Position>, TraciError> {
        match self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_SHAPE, lane_id)? {
            Value::Polygon(p) => Ok(p.into_iter().map(|(x, y)| Position { x, y }).collect()),
            v => Err(unexpected(c::VAR_SHAPE, lane_id, "polygon", &v)),
        }
    }
    /// Length of a lane.
    pub fn lane_length(&mut self, lane_id: &str) -> Result<f64, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_LENGTH, lane_id)?;
        as_f64(v, c::VAR_LENGTH, lane_id)
    }
    /// Width of a lane.
    pub fn lane_width(&mut self, lane_id: &str) -> Result<f64, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::VAR_WIDTH, lane_id)?;
        as_f64(v, c::VAR_WIDTH, lane_id)
    }
    /// Outgoing connections of a lane, with the internal lane each goes through.
    pub fn lane_links(&mut self, lane_id: &str) -> Result<Vec<LaneLink>, TraciError> {
        let v = self.get(c::CMD_GET_LANE_VARIABLE, c::LANE_LINKS, lane_id)?;
        parse_links(v, lane_id)
    }

    /// Simulation time.
    pub fn sim_time(&mut self) -> Result<f64, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_TIME, "")?;
        as_f64(v, c::VAR_TIME, "")
    }
    /// Step length.
    pub fn delta_t(&mut self) -> Result<f64, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_DELTA_T, "")?;
        as_f64(v, c::VAR_DELTA_T, "")
    }
    /// Vehicles in the network plus those waiting to be inserted.
    pub fn min_expected(&mut self) -> Result<i32, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_MIN_EXPECTED_VEHICLES, "")?;
        as_i32(v, c::VAR_MIN_EXPECTED_VEHICLES, "")
    }
    /// Ids of the vehicles in collisions during the last step.
    pub fn colliding_vehicle_ids(&mut self) -> Result<Vec<VehicleId>, TraciError> {
        let v = self.get(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLIDING_VEHICLES_IDS, "")?;
        Ok(as_string_list(v, c::VAR_COLLIDING_VEHICLES_IDS, "")?.iter().map(VehicleId::new).collect())
    }
    /// Collisions of the last step.
    pub fn collisions(&mut self) -> Result<Vec<Collision>, TraciError> {
        self.get_with(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLISIONS, "", read_collisions)
    }
}
