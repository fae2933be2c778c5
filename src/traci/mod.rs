//! TraCI: SUMO's socket protocol. `proto` is the pure (sans-IO) encoder/decoder; `client` is a
//! thin blocking TCP layer on top.
