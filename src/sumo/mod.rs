//! SUMO adapter: launching the binary and (later) observing and actuating vehicles.

pub mod launch;
