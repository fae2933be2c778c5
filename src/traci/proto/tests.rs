use super::*;

#[test]
fn short_and_long_command_forms() {
    let mut out = Vec::new();
    encode_get(&mut out, c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, "v0");
    assert_eq!(out, [9, 0xa4, 0x40, 0, 0, 0, 2, b'v', b'0']);
    let long_id = "x".repeat(300);
    let mut out = Vec::new();
    encode_get(&mut out, c::CMD_GET_VEHICLE_VARIABLE, c::VAR_SPEED, &long_id);
    assert_eq!(out[0], 0);
    assert_eq!(u32::from_be_bytes([out[1], out[2], out[3], out[4]]) as usize, out.len());
    let cmds = decode_commands(&out).unwrap();
    assert_eq!(
        cmds,
        vec![Command::Get { cmd: 0xa4, var: 0x40, id: long_id, param: None }]
    );
}

#[test]
fn incomplete_message_is_none() {
    let mut msg = Vec::new();
    let s = start_message(&mut msg);
    encode_simstep(&mut msg, 1.0);
    finish_message(&mut msg, s);
    for cut in 0..msg.len() {
        assert_eq!(split_message(&msg[..cut]).unwrap(), None);
    }
    let (body, used) = split_message(&msg).unwrap().unwrap();
    assert_eq!(used, msg.len());
    assert_eq!(decode_commands(body).unwrap(), vec![Command::SimStep(1.0)]);
}

#[test]
fn impossible_message_lengths_are_errors() {
    assert!(split_message(&[0, 0, 0, 3]).is_err());
    assert!(split_message(&[0xff, 0xff, 0xff, 0xff]).is_err());
    assert_eq!(split_message(&[0, 0, 0, 4]).unwrap(), Some((&[][..], 4)));
}

#[test]
fn wrong_command_reports_offset() {
    let mut body = Vec::new();
    encode_status(&mut body, &Status { command: 0x02, result: 0, description: String::new() });
    let e = decode_reply(&body, &[Expect::StatusOnly(0xc4)]).unwrap_err();
    assert_eq!(e.offset, 0);
    assert!(matches!(e.kind, ProtoErrorKind::WrongCommand { expected: 0xc4, found: 0x02 }));
}
