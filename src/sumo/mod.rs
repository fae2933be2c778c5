//! SUMO adapter: launching the binary and (later) observing and actuating vehicles.
pub mod net;
pub mod inputs;
