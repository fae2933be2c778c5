//! Property tests of the TraCI protocol core: encode/decode round trips and no panics on
//! arbitrary or corrupted bytes.

use ceim::traci::constants as c;
use ceim::traci::proto::{self, Command, Expect, Payload, Reader, Reply, Status, SubVar, SubscriptionResult, Value};
use proptest::prelude::*;

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e9..1e9f64, Just(0.0), Just(c::INVALID_DOUBLE_VALUE), Just(f64::MAX)]
}

fn text() -> impl Strategy<Value = String> {
    prop_oneof![".{0,12}", "[a-z_:0-9]{0,300}"]
}

fn value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        any::<u8>().prop_map(Value::UByte),
        any::<i8>().prop_map(Value::Byte),
        any::<i32>().prop_map(Value::Int),
        finite().prop_map(Value::Double),
        text().prop_map(Value::String),
        prop::collection::vec(text(), 0..5).prop_map(Value::StringList),
        prop::collection::vec(finite(), 0..5).prop_map(Value::DoubleList),
        (finite(), finite()).prop_map(|(x, y)| Value::Pos2D(x, y)),
        (finite(), finite(), finite()).prop_map(|(x, y, z)| Value::Pos3D(x, y, z)),
        (finite(), finite()).prop_map(|(x, y)| Value::LonLat(x, y)),
        (finite(), finite(), finite()).prop_map(|(x, y, z)| Value::LonLatAlt(x, y, z)),
        (text(), finite(), any::<u8>()).prop_map(|(r, p, l)| Value::RoadMap(r, p, l)),
        prop::collection::vec((finite(), finite()), 0..300).prop_map(Value::Polygon),
        any::<[u8; 4]>().prop_map(Value::Color),
    ];
    leaf.prop_recursive(3, 24, 6, |inner| prop::collection::vec(inner, 0..6).prop_map(Value::Compound))
}

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::GetVersion),
        Just(Command::Close),
        any::<i32>().prop_map(Command::SetOrder),
        finite().prop_map(Command::SimStep),
        (0xa0u8..=0xaf, any::<u8>(), text(), prop::option::of(value()))
            .prop_map(|(cmd, var, id, param)| Command::Get { cmd, var, id, param }),
        (0xc0u8..=0xcf, any::<u8>(), text(), value()).prop_map(|(cmd, var, id, value)| Command::Set { cmd, var, id, value }),
        (0xd0u8..=0xdf, finite(), finite(), text(), prop::collection::vec(any::<u8>(), 0..12))
            .prop_map(|(cmd, begin, end, id, vars)| Command::Subscribe { cmd, begin, end, id, vars }),
    ]
}

fn sub_result(response: u8) -> impl Strategy<Value = SubscriptionResult> {
    (
        text(),
        prop::collection::vec((any::<u8>(), prop_oneof![value().prop_map(Ok), text().prop_map(Err)]), 0..6),
    )
        .prop_map(move |(id, vars)| SubscriptionResult {
            response,
            id,
            vars: vars.into_iter().map(|(var, value)| SubVar { var, value }).collect(),
        })
}

/// A reply and what its command expects.
fn reply() -> impl Strategy<Value = (Expect, Reply)> {
    let status = |command: u8, ok: bool, description: String| Status {
        command,
        result: if ok { c::RTYPE_OK } else { c::RTYPE_ERR },
        description: if ok { String::new() } else { description },
    };
    prop_oneof![
        (any::<bool>(), text(), 0xc0u8..=0xcf).prop_map(move |(ok, d, cmd)| (
            Expect::StatusOnly(cmd),
            Reply { status: status(cmd, ok, d), payload: Payload::None }
        )),
        (any::<i32>(), text()).prop_map(move |(api, identifier)| (
            Expect::Version,
            Reply { status: status(c::CMD_GETVERSION, true, String::new()), payload: Payload::Version { api, identifier } }
        )),
        (any::<u8>(), text(), value(), 0xa0u8..=0xaf).prop_map(move |(var, id, value, cmd)| (
            Expect::Get(cmd + 0x10),
            Reply {
                status: status(cmd, true, String::new()),
                payload: Payload::Get { response: cmd + 0x10, var, id, value }
            }
        )),
        (text(), 0xa0u8..=0xaf).prop_map(move |(d, cmd)| (
            Expect::Get(cmd + 0x10),
            Reply { status: status(cmd, false, d), payload: Payload::None }
        )),
        prop::collection::vec(sub_result(c::RESPONSE_SUBSCRIBE_VEHICLE_VARIABLE), 0..4).prop_map(move |subs| (
            Expect::Step,
            Reply { status: status(c::CMD_SIMSTEP, true, String::new()), payload: Payload::Subscriptions(subs) }
        )),
        sub_result(c::RESPONSE_SUBSCRIBE_SIM_VARIABLE).prop_map(move |sub| (
            Expect::Subscribe(c::RESPONSE_SUBSCRIBE_SIM_VARIABLE),
            Reply {
                status: status(c::CMD_SUBSCRIBE_SIM_VARIABLE, true, String::new()),
                payload: Payload::Subscriptions(vec![sub])
            }
        )),
    ]
}

fn expect() -> impl Strategy<Value = Expect> {
    prop_oneof![
        any::<u8>().prop_map(Expect::StatusOnly),
        Just(Expect::Version),
        Just(Expect::Step),
        any::<u8>().prop_map(Expect::Get),
        any::<u8>().prop_map(Expect::Subscribe),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn values_round_trip(v in value()) {
        let mut b = Vec::new();
        v.encode(&mut b);
        let mut r = Reader::new(&b);
        let back = r.value().unwrap();
        prop_assert_eq!(r.remaining(), 0);
        prop_assert_eq!(back, v);
    }

    #[test]
    fn commands_round_trip(cmds in prop::collection::vec(command(), 0..6)) {
        let mut msg = Vec::new();
        let s = proto::start_message(&mut msg);
        for c in &cmds { c.encode(&mut msg); }
        proto::finish_message(&mut msg, s);
        let (body, used) = proto::split_message(&msg).unwrap().unwrap();
        prop_assert_eq!(used, msg.len());
        prop_assert_eq!(proto::decode_commands(body).unwrap(), cmds);
    }

    #[test]
    fn replies_round_trip(replies in prop::collection::vec(reply(), 0..6)) {
        let mut body = Vec::new();
        for (_, r) in &replies { proto::encode_reply(&mut body, r); }
        let expects: Vec<Expect> = replies.iter().map(|(e, _)| *e).collect();
        let back = proto::decode_reply(&body, &expects).unwrap();
        let want: Vec<Reply> = replies.into_iter().map(|(_, r)| r).collect();
        prop_assert_eq!(back, want);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512),
                                   expects in prop::collection::vec(expect(), 0..4)) {
        let _ = proto::split_message(&bytes);
        let _ = proto::decode_commands(&bytes);
        let _ = proto::decode_reply(&bytes, &expects);
        let mut r = Reader::new(&bytes);
        while r.value().is_ok() {}
        let mut r = Reader::new(&bytes);
        let _ = r.subscription_result();
    }

    #[test]
    fn corrupted_valid_replies_never_panic(replies in prop::collection::vec(reply(), 1..4),
                                           flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6)) {
        let mut body = Vec::new();
        for (_, r) in &replies { proto::encode_reply(&mut body, r); }
        let expects: Vec<Expect> = replies.iter().map(|(e, _)| *e).collect();
        for (i, b) in flips { let i = i.index(body.len()); body[i] = b; }
        let _ = proto::decode_reply(&body, &expects);
    }

    #[test]
    fn truncated_replies_are_errors(replies in prop::collection::vec(reply(), 1..4), cut in any::<prop::sample::Index>()) {
        let mut body = Vec::new();
        for (_, r) in &replies { proto::encode_reply(&mut body, r); }
        let expects: Vec<Expect> = replies.iter().map(|(e, _)| *e).collect();
        let cut = cut.index(body.len());
        prop_assert!(proto::decode_reply(&body[..cut], &expects).is_err());
    }
}

#[test]
fn huge_declared_counts_do_not_allocate_or_panic() {
    // a string list claiming 2^31-1 entries in a 9-byte buffer
    let bytes = [c::TYPE_STRINGLIST, 0x7f, 0xff, 0xff, 0xff, 0, 0, 0, 0];
    assert!(Reader::new(&bytes).value().is_err());
    let bytes = [c::TYPE_POLYGON, 0, 0x7f, 0xff, 0xff, 0xff];
    assert!(Reader::new(&bytes).value().is_err());
    let bytes = [c::TYPE_COMPOUND, 0x7f, 0xff, 0xff, 0xff];
    assert!(Reader::new(&bytes).value().is_err());
    // deeply nested compounds stop with an error instead of overflowing the stack
    let mut deep = Vec::new();
    for _ in 0..10_000 {
        deep.extend_from_slice(&[c::TYPE_COMPOUND, 0, 0, 0, 1]);
    }
    assert!(Reader::new(&deep).value().is_err());
}

mod step_decoder {
    use super::*;
    use ceim::traci::VehicleId;
    use ceim::traci::{StepDecoder, StepResult};

    #[derive(Debug, Clone)]
    struct Veh {
        id: String,
        pos: (f64, f64),
        speed: f64,
        angle: f64,
        lane: String,
        lane_pos: f64,
        road: String,
        accel: f64,
        route_index: i32,
        lane_index: i32,
    }

    fn veh() -> impl Strategy<Value = Veh> {
        (
            "[a-z0-9_.]{1,20}",
            (finite(), finite()),
            (finite(), finite(), finite()),
            ("[a-z_:0-9]{1,12}", "[a-z_:0-9]{1,12}"),
            (finite(), any::<i32>(), any::<i32>()),
        )
            .prop_map(|(id, pos, (speed, angle, lane_pos), (lane, road), (accel, route_index, lane_index))| Veh {
                id,
                pos,
                speed,
                angle,
                lane,
                lane_pos,
                road,
                accel,
                route_index,
                lane_index,
            })
    }

    fn encode_step(time: f64, departed: &[String], min_expected: i32, vehs: &[Veh]) -> Vec<u8> {
        let sim = SubscriptionResult {
            response: c::RESPONSE_SUBSCRIBE_SIM_VARIABLE,
            id: String::new(),
            vars: vec![
                SubVar { var: c::VAR_TIME, value: Ok(Value::Double(time)) },
                SubVar { var: c::VAR_DEPARTED_VEHICLES_IDS, value: Ok(Value::StringList(departed.to_vec())) },
                SubVar { var: c::VAR_ARRIVED_VEHICLES_IDS, value: Ok(Value::StringList(vec![])) },
                SubVar { var: c::VAR_MIN_EXPECTED_VEHICLES, value: Ok(Value::Int(min_expected)) },
                SubVar { var: c::VAR_COLLIDING_VEHICLES_IDS, value: Ok(Value::StringList(departed.iter().take(2).cloned().collect())) },
            ],
        };
        let mut subs = vec![sim];
        for v in vehs {
            subs.push(SubscriptionResult {
                response: c::RESPONSE_SUBSCRIBE_VEHICLE_VARIABLE,
                id: v.id.clone(),
                vars: vec![
                    SubVar { var: c::VAR_POSITION, value: Ok(Value::Pos2D(v.pos.0, v.pos.1)) },
                    SubVar { var: c::VAR_SPEED, value: Ok(Value::Double(v.speed)) },
                    SubVar { var: c::VAR_ANGLE, value: Ok(Value::Double(v.angle)) },
                    SubVar { var: c::VAR_LANE_ID, value: Ok(Value::String(v.lane.clone())) },
                    SubVar { var: c::VAR_LANEPOSITION, value: Ok(Value::Double(v.lane_pos)) },
                    SubVar { var: c::VAR_ROAD_ID, value: Ok(Value::String(v.road.clone())) },
                    SubVar { var: c::VAR_ACCELERATION, value: Ok(Value::Double(v.accel)) },
                    SubVar { var: c::VAR_ROUTE_INDEX, value: Ok(Value::Int(v.route_index)) },
                    SubVar { var: c::VAR_LANE_INDEX, value: Ok(Value::Int(v.lane_index)) },
                    // a variable SUMO could not compute stays None, it does not fail the step
                    SubVar { var: c::VAR_LENGTH, value: Err("not available".into()) },
                ],
            });
        }
        let mut body = Vec::new();
        proto::encode_reply(
            &mut body,
            &Reply {
                status: Status { command: c::CMD_SIMSTEP, result: c::RTYPE_OK, description: String::new() },
                payload: Payload::Subscriptions(subs),
            },
        );
        body
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        #[test]
        fn the_client_step_decoder_reads_what_was_encoded(
            time in finite(), min_expected in any::<i32>(),
            departed in prop::collection::vec("[a-z0-9]{1,8}", 0..5),
            vehs in prop::collection::vec(veh(), 0..20),
        ) {
            let body = encode_step(time, &departed, min_expected, &vehs);
            let mut d = StepDecoder::new();
            let mut res = StepResult::default();
            let mut r = Reader::new(&body);
            d.read_step(&mut r, &mut res).unwrap();
            prop_assert_eq!(r.remaining(), 0);
            prop_assert_eq!(res.time, time);
            prop_assert_eq!(res.min_expected, min_expected);
            let dep: Vec<VehicleId> = departed.iter().map(VehicleId::new).collect();
            prop_assert_eq!(&res.departed, &dep);
            prop_assert_eq!(res.colliding.len(), departed.len().min(2));
            prop_assert_eq!(res.vehicles.len(), vehs.len());
            for (s, v) in res.vehicles.iter().zip(&vehs) {
                prop_assert_eq!(s.id.as_str(), v.id.as_str());
                let p = s.position.unwrap();
                prop_assert_eq!((p.x, p.y), v.pos);
                prop_assert_eq!(s.speed.unwrap(), v.speed);
                prop_assert_eq!(s.angle.unwrap(), v.angle.to_radians());
                prop_assert_eq!(s.lane_id.as_deref(), Some(v.lane.as_str()));
                prop_assert_eq!(s.lane_position.unwrap(), v.lane_pos);
                prop_assert_eq!(s.road_id.as_deref(), Some(v.road.as_str()));
                prop_assert_eq!(s.acceleration.unwrap(), v.accel);
                prop_assert_eq!(s.route_index, Some(v.route_index));
                prop_assert_eq!(s.lane_index, Some(v.lane_index));
            }
        }

        #[test]
        fn the_client_step_decoder_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400),
                                                 flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
                                                 vehs in prop::collection::vec(veh(), 0..3)) {
            let mut d = StepDecoder::new();
            let mut res = StepResult::default();
            let _ = d.read_step(&mut Reader::new(&bytes), &mut res);
            let mut body = encode_step(1.0, &[], 1, &vehs);
            for (i, b) in flips { let i = i.index(body.len()); body[i] = b; }
            let mut res = StepResult::default();
            let _ = d.read_step(&mut Reader::new(&body), &mut res);
            for cut in 0..body.len() {
                let mut res = StepResult::default();
                let _ = d.read_step(&mut Reader::new(&body[..cut]), &mut res);
            }
        }
    }
}
