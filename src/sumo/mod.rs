//! SUMO adapter: launching the binary, generating a run's inputs, and the closed loop.

pub mod cosim;
pub mod inputs;
pub mod launch;
pub mod method;
pub mod net;
pub mod run;
