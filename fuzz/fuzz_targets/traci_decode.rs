//! Fuzzes the TraCI decoder: arbitrary bytes must never panic, and whatever decodes must
//! re-encode to bytes that decode to the same thing.
#![no_main]

use ceim::traci::proto::{self, Expect, Reader};
use libfuzzer_sys::fuzz_target;

const EXPECTS: [Expect; 6] = [
    Expect::StatusOnly(0xc4),
    Expect::Version,
    Expect::Step,
    Expect::Get(0xb4),
    Expect::Subscribe(0xe4),
    Expect::Get(0xbb),
];

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    // the first byte picks up to four expected replies
    let sel = data[0];
    let n = (sel & 3) as usize + 1;
    let expects: Vec<Expect> = (0..n).map(|i| EXPECTS[((sel >> 2) as usize + i) % EXPECTS.len()]).collect();
    let bytes = &data[1..];
    let _ = proto::split_message(bytes);
    if let Ok(cmds) = proto::decode_commands(bytes) {
        let mut again = Vec::new();
        for c in &cmds {
            c.encode(&mut again);
        }
        let back = proto::decode_commands(&again).expect("re-encoded commands decode");
        let mut again2 = Vec::new();
        for c in &back {
            c.encode(&mut again2);
        }
        assert_eq!(again, again2);
    }
    if let Ok(replies) = proto::decode_reply(bytes, &expects) {
        let mut again = Vec::new();
        for r in &replies {
            proto::encode_reply(&mut again, r);
        }
        let back = proto::decode_reply(&again, &expects).expect("re-encoded replies decode");
        let mut again2 = Vec::new();
        for r in &back {
            proto::encode_reply(&mut again2, r);
        }
        assert_eq!(again, again2);
    }
    let mut r = Reader::new(bytes);
    while r.value().is_ok() {}
    // the client's own step decoder
    let mut d = ceim::traci::StepDecoder::new();
    let mut res = ceim::traci::StepResult::default();
    let _ = d.read_step(&mut Reader::new(bytes), &mut res);
});
