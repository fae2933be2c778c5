//! Byte-level fixtures of real SUMO 1.28 replies, stored in `tests/fixtures/traci/`.
//!
//! Each fixture `<name>.req` holds the command bytes ceim sent (message body) and `<name>.bin`
//! the whole reply message SUMO returned. They were captured once from the real binary with
//!
//!     cargo test --release --test traci_fixtures -- --ignored capture
//!
//! and the normal tests check that (a) ceim's encoders still produce exactly the stored request
//! bytes, (b) the decoder reads every stored reply into the expected values, (c) re-encoding the
//! decoded reply gives back SUMO's bytes, and (d) every truncation is reported, never a panic.

mod traci_support;

use ceim::traci::constants as c;
use ceim::traci::proto::{self, Command, Expect, Payload, Reply, Value};
use std::path::PathBuf;
use traci_support::*;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/traci")
}

const ALL_VEH_VARS: [u8; 9] = [
    c::VAR_POSITION,
    c::VAR_SPEED,
    c::VAR_ANGLE,
    c::VAR_LANE_ID,
    c::VAR_LANEPOSITION,
    c::VAR_ROAD_ID,
    c::VAR_ACCELERATION,
    c::VAR_ROUTE_INDEX,
    c::VAR_LANE_INDEX,
];
const SIM_VARS: [u8; 5] = [
    c::VAR_TIME,
    c::VAR_DEPARTED_VEHICLES_IDS,
    c::VAR_ARRIVED_VEHICLES_IDS,
    c::VAR_MIN_EXPECTED_VEHICLES,
    c::VAR_COLLIDING_VEHICLES_IDS,
];
const ALWAYS: f64 = c::INVALID_DOUBLE_VALUE;
/// A vehicle id long enough that its subscription result needs the long command form.
fn long_id() -> String {
    format!("long_{}", "x".repeat(300))
}

fn get(cmd: u8, var: u8, id: &str) -> Command {
    Command::Get { cmd, var, id: id.to_string(), param: None }
}
fn set_double(var: u8, id: &str, v: f64) -> Command {
    Command::Set { cmd: c::CMD_SET_VEHICLE_VARIABLE, var, id: id.to_string(), value: Value::Double(v) }
}
fn set_int(var: u8, id: &str, v: i32) -> Command {
    Command::Set { cmd: c::CMD_SET_VEHICLE_VARIABLE, var, id: id.to_string(), value: Value::Int(v) }
}
fn sub_vehicle(id: &str) -> Command {
    Command::Subscribe { cmd: c::CMD_SUBSCRIBE_VEHICLE_VARIABLE, begin: ALWAYS, end: ALWAYS, id: id.to_string(), vars: ALL_VEH_VARS.to_vec() }
}

/// The fixtures: name and the commands of its request, captured in this order on one run of the
/// collision scenario.
fn script() -> Vec<(Option<&'static str>, Vec<Command>)> {
    let lid = long_id();
    let mut s: Vec<(Option<&'static str>, Vec<Command>)> = vec![
        (Some("get_version"), vec![Command::GetVersion]),
        (Some("set_order"), vec![Command::SetOrder(1)]),
        (
            Some("subscribe_sim"),
            vec![Command::Subscribe { cmd: c::CMD_SUBSCRIBE_SIM_VARIABLE, begin: ALWAYS, end: ALWAYS, id: String::new(), vars: SIM_VARS.to_vec() }],
        ),
        (Some("step_departures"), vec![Command::SimStep(0.0)]),
        (Some("subscribe_vehicle"), vec![sub_vehicle("minor")]),
        (
            Some("set_batch_and_step"),
            vec![
                set_int(c::VAR_SPEEDSETMODE, "minor", 32),
                set_int(c::VAR_SPEEDSETMODE, "major", 32),
                set_double(c::VAR_SPEED, "minor", 1.0),
                set_double(c::VAR_SPEED, "major", 1.0),
                set_double(c::VAR_SPEED, "nobody", 1.0),
                Command::SimStep(0.0),
            ],
        ),
        (Some("get_speed"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, "minor")]),
        (Some("get_position"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_POSITION, "minor")]),
        (Some("get_lane_id"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_LANE_ID, "minor")]),
        (Some("get_route"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_EDGES, "minor")]),
        (Some("get_id_list"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::TRACI_ID_LIST, "")]),
        (Some("get_route_index"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_ROUTE_INDEX, "minor")]),
        (Some("get_lane_shape"), vec![get(c::CMD_GET_LANE_VARIABLE, c::VAR_SHAPE, ":C_2_0")]),
        (Some("get_lane_links"), vec![get(c::CMD_GET_LANE_VARIABLE, c::LANE_LINKS, "north_in_0")]),
        (Some("get_min_expected"), vec![get(c::CMD_GET_SIM_VARIABLE, c::VAR_MIN_EXPECTED_VEHICLES, "")]),
        (Some("get_unknown_vehicle"), vec![get(c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, "nobody")]),
    ];
    // (capture steps until the collision is reported before the next two)
    s.push((Some("get_collisions"), vec![get(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLISIONS, "")]));
    s.push((Some("get_colliding_ids"), vec![get(c::CMD_GET_SIM_VARIABLE, c::VAR_COLLIDING_VEHICLES_IDS, "")]));
    // (capture steps until the long-id vehicle departs before the next one)
    s.push((Some("subscribe_long_id"), vec![sub_vehicle(&lid)]));
    s.push((Some("step_long_form"), vec![Command::SimStep(0.0)]));
    s.push((Some("close"), vec![Command::Close]));
    s
}

fn request_bytes(cmds: &[Command]) -> Vec<u8> {
    let mut b = Vec::new();
    for c in cmds {
        c.encode(&mut b);
    }
    b
}

fn expects(cmds: &[Command]) -> Vec<Expect> {
    cmds.iter().map(Command::expect).collect()
}

#[test]
#[ignore = "captures fixtures from the real SUMO; run once with --ignored"]
fn capture() {
    let work = scratch("capture");
    let lid = long_id();
    let routes = lab_routes(
        &work,
        &[
            Veh { id: "minor", edges: "north_in south_out", depart: 0.0 },
            Veh { id: "major", edges: "west_in east_out", depart: 0.0 },
            Veh { id: &lid, edges: "east_in west_out", depart: 4.0 },
        ],
    );
    let mut sumo = launch_lab(&work, &routes, &[]);
    std::fs::create_dir_all(dir()).unwrap();
    // steps once; returns the simulation subscription's value of `var`
    let step_sim_var = |client: &mut ceim::traci::Client, var: u8| -> Value {
        let raw = client.raw_exchange(&request_bytes(&[Command::SimStep(0.0)])).unwrap();
        let (body, _) = proto::split_message(&raw).unwrap().unwrap();
        let rep = proto::decode_reply(body, &[Expect::Step]).unwrap();
        let Payload::Subscriptions(subs) = &rep[0].payload else { panic!() };
        let sim = subs.iter().find(|s| s.response == c::RESPONSE_SUBSCRIBE_SIM_VARIABLE).unwrap();
        sim.vars.iter().find(|v| v.var == var).unwrap().value.clone().unwrap()
    };
    for (name, cmds) in script() {
        let until = match name {
            Some("get_collisions") => Some((c::VAR_COLLIDING_VEHICLES_IDS, None)),
            Some("subscribe_long_id") => Some((c::VAR_DEPARTED_VEHICLES_IDS, Some(lid.clone()))),
            _ => None,
        };
        if let Some((var, want)) = until {
            let mut n = 0;
            loop {
                n += 1;
                assert!(n < 400, "condition for {name:?} never met");
                match step_sim_var(&mut sumo.client, var) {
                    Value::StringList(l) if !l.is_empty() && want.as_ref().is_none_or(|w| l.contains(w)) => break,
                    _ => {}
                }
            }
        }
        let raw = sumo.client.raw_exchange(&request_bytes(&cmds)).unwrap();
        if let Some(name) = name {
            std::fs::write(dir().join(format!("{name}.req")), request_bytes(&cmds)).unwrap();
            std::fs::write(dir().join(format!("{name}.bin")), &raw).unwrap();
        }
    }
    let _ = sumo.process.wait_timeout(std::time::Duration::from_secs(5));
}

fn load(name: &str) -> (Vec<u8>, Vec<u8>) {
    let req = std::fs::read(dir().join(format!("{name}.req"))).unwrap_or_else(|e| panic!("fixture {name}.req: {e}"));
    let rep = std::fs::read(dir().join(format!("{name}.bin"))).unwrap_or_else(|e| panic!("fixture {name}.bin: {e}"));
    (req, rep)
}

fn decoded() -> Vec<(&'static str, Vec<Reply>, Vec<u8>)> {
    let mut out = Vec::new();
    for (name, cmds) in script() {
        let Some(name) = name else { continue };
        let (req, rep) = load(name);
        assert_eq!(request_bytes(&cmds), req, "{name}: ceim's encoding changed");
        assert_eq!(proto::decode_commands(&req).unwrap(), cmds, "{name}: request does not decode back");
        let (body, used) = proto::split_message(&rep).unwrap().unwrap_or_else(|| panic!("{name}: incomplete"));
        assert_eq!(used, rep.len(), "{name}");
        if name == "get_collisions" {
            continue; // checked by the_collision_compound_decodes_with_the_dedicated_reader
        }
        let replies = proto::decode_reply(body, &expects(&cmds)).unwrap_or_else(|e| panic!("{name}: {e}"));
        out.push((name, replies, rep));
    }
    out
}

fn by_name<'a>(all: &'a [(&'static str, Vec<Reply>, Vec<u8>)], name: &str) -> &'a [Reply] {
    &all.iter().find(|(n, _, _)| *n == name).unwrap().1
}

fn get_value(replies: &[Reply]) -> &Value {
    match &replies.last().unwrap().payload {
        Payload::Get { value, .. } => value,
        p => panic!("not a get payload: {p:?}"),
    }
}

#[test]
fn every_fixture_decodes_and_reencodes_to_sumo_s_bytes() {
    let all = decoded();
    assert!(all.len() >= 20, "{} fixtures", all.len());
    for (name, replies, rep) in &all {
        let mut again = Vec::new();
        let s = proto::start_message(&mut again);
        for r in replies {
            proto::encode_reply(&mut again, r);
        }
        proto::finish_message(&mut again, s);
        assert_eq!(&again, rep, "{name}: re-encoding differs from SUMO's bytes");
    }
}

#[test]
fn fixture_values_are_what_sumo_said() {
    let all = decoded();
    match &by_name(&all, "get_version")[0].payload {
        Payload::Version { api, identifier } => {
            assert_eq!(*api, 22);
            assert!(identifier.contains("1.28"), "{identifier}");
        }
        p => panic!("{p:?}"),
    }
    assert!(by_name(&all, "set_order")[0].status.is_ok());
    // the first step: both vehicles departed, reported by the simulation subscription
    let step = &by_name(&all, "step_departures")[0];
    let Payload::Subscriptions(subs) = &step.payload else { panic!("{step:?}") };
    assert_eq!(subs.len(), 1);
    assert_eq!(subs[0].response, c::RESPONSE_SUBSCRIBE_SIM_VARIABLE);
    let departed = subs[0].vars.iter().find(|v| v.var == c::VAR_DEPARTED_VEHICLES_IDS).unwrap();
    assert_eq!(departed.value, Ok(Value::StringList(vec!["minor".into(), "major".into()])));
    let time = subs[0].vars.iter().find(|v| v.var == c::VAR_TIME).unwrap();
    assert_eq!(time.value, Ok(Value::Double(0.05)));
    // batched sets: four accepted, the unknown vehicle refused, the step still done
    let batch = by_name(&all, "set_batch_and_step");
    assert_eq!(batch.len(), 6);
    assert!(batch[..4].iter().all(|r| r.status.is_ok()));
    assert_eq!(batch[4].status.result, c::RTYPE_ERR);
    assert!(batch[4].status.description.contains("'nobody' is not known"), "{:?}", batch[4].status);
    let Payload::Subscriptions(subs) = &batch[5].payload else { panic!() };
    assert_eq!(subs.len(), 2, "simulation and vehicle 'minor'");
    let minor = subs.iter().find(|s| s.id == "minor").unwrap();
    assert_eq!(minor.vars.len(), 9);
    assert_eq!(minor.vars[1], proto::SubVar { var: c::VAR_SPEED, value: Ok(Value::Double(1.0)) });
    // getters
    assert_eq!(get_value(by_name(&all, "get_speed")), &Value::Double(1.0));
    let Value::Pos2D(x, _) = get_value(by_name(&all, "get_position")) else { panic!() };
    assert!((x + 0.15).abs() < 1e-9, "minor drives down the x = -0.15 lane");
    assert_eq!(get_value(by_name(&all, "get_lane_id")), &Value::String("north_in_0".into()));
    assert_eq!(get_value(by_name(&all, "get_route")), &Value::StringList(vec!["north_in".into(), "south_out".into()]));
    assert_eq!(get_value(by_name(&all, "get_id_list")), &Value::StringList(vec!["major".into(), "minor".into()]));
    assert_eq!(get_value(by_name(&all, "get_route_index")), &Value::Int(0));
    let Value::Polygon(shape) = get_value(by_name(&all, "get_lane_shape")) else { panic!() };
    assert_eq!(shape.first(), Some(&(-0.15, 0.3)));
    assert_eq!(shape.last(), Some(&(0.3, -0.15)));
    let links = ceim::traci::client::parse_links(get_value(by_name(&all, "get_lane_links")).clone(), "north_in_0").unwrap();
    assert_eq!(links.len(), 3);
    assert_eq!(get_value(by_name(&all, "get_min_expected")), &Value::Int(3));
    let unknown = &by_name(&all, "get_unknown_vehicle")[0];
    assert_eq!(unknown.status.result, c::RTYPE_ERR);
    assert_eq!(unknown.payload, Payload::None);
    assert_eq!(unknown.status.description, "Vehicle 'nobody' is not known.");
    // collision ids
    assert_eq!(get_value(by_name(&all, "get_colliding_ids")), &Value::StringList(vec!["minor".into(), "major".into()]));
    // the long-id vehicle's subscription result uses the long command form
    let (_, rep) = load("step_long_form");
    assert!(rep.windows(5).any(|w| w[0] == 0 && w[4] > 0 && u32::from_be_bytes([w[1], w[2], w[3], w[4]]) > 255));
    let long = &by_name(&all, "step_long_form")[0];
    let Payload::Subscriptions(subs) = &long.payload else { panic!() };
    assert!(subs.iter().any(|s| s.id == long_id()));
    assert!(by_name(&all, "close")[0].status.is_ok());
}

#[test]
fn the_collision_compound_decodes_with_the_dedicated_reader() {
    // SUMO's getCollisions compound says 5 items but carries 1 + 9: the generic decoder sees a
    // length mismatch (an error, not a panic), the dedicated reader gets the collision
    let (_, rep) = load("get_collisions");
    let (body, _) = proto::split_message(&rep).unwrap().unwrap();
    let e = proto::decode_reply(body, &[Expect::Get(c::RESPONSE_GET_SIM_VARIABLE)]).unwrap_err();
    assert!(matches!(e.kind, proto::ProtoErrorKind::LengthMismatch { .. }), "{e}");
    let mut r = proto::Reader::new(body);
    assert!(r.status(c::CMD_GET_SIM_VARIABLE).unwrap().is_ok());
    let (id, end) = r.command_header().unwrap();
    assert_eq!(id, c::RESPONSE_GET_SIM_VARIABLE);
    assert_eq!(r.u8().unwrap(), c::VAR_COLLISIONS);
    assert_eq!(r.str().unwrap(), "");
    let cs = ceim::traci::client::read_collisions(&mut r).unwrap();
    assert_eq!(r.pos(), end);
    assert_eq!(cs.len(), 1);
    assert_eq!(cs[0].kind, "junction");
    let mut pair = [cs[0].collider.as_str(), cs[0].victim.as_str()];
    pair.sort();
    assert_eq!(pair, ["major", "minor"]);
}

#[test]
fn every_truncation_of_every_fixture_is_an_error_not_a_panic() {
    for (name, cmds) in script() {
        let Some(name) = name else { continue };
        let (_, rep) = load(name);
        let body = &rep[4..];
        for cut in 0..body.len() {
            assert!(proto::split_message(&rep[..cut + 4]).unwrap().is_none() || cut + 4 == rep.len());
            let r = proto::decode_reply(&body[..cut], &expects(&cmds));
            assert!(r.is_err(), "{name}: a truncation at {cut} decoded");
        }
    }
}

#[test]
fn the_client_step_decoder_reads_the_real_step_replies() {
    use ceim::traci::{StepDecoder, StepResult};
    let mut d = StepDecoder::new();
    // first step: both vehicles departed
    let (_, rep) = load("step_departures");
    let mut res = StepResult::default();
    let mut r = proto::Reader::new(&rep[4..]);
    d.read_step(&mut r, &mut res).unwrap();
    assert_eq!(r.remaining(), 0);
    assert_eq!(res.time, 0.05);
    let dep: Vec<&str> = res.departed.iter().map(|v| v.as_str()).collect();
    assert_eq!(dep, ["minor", "major"]);
    assert_eq!(res.min_expected, 3);
    // the long-form step: every subscribed vehicle with all nine variables
    let (_, rep) = load("step_long_form");
    let mut res = StepResult::default();
    let mut r = proto::Reader::new(&rep[4..]);
    d.read_step(&mut r, &mut res).unwrap();
    assert_eq!(r.remaining(), 0);
    let long = res.vehicle(&ceim::traci::VehicleId::new(long_id())).expect("long-id vehicle");
    assert_eq!(long.road_id.as_deref(), Some("east_in"));
    assert!(long.position.is_some() && long.speed.is_some() && long.lane_index == Some(0));
}
