//! The parts of a SUMO network file (`.net.xml`) the co-simulation needs: lanes with their
//! lengths and shapes, and the connections (with the internal `via` lanes) through junctions.
//! Parsed with `quick-xml`.
//!
//! Also the right of way SUMO uses (`<request>` foes/response of each junction, traffic-light
//! programs), which `tests/net_conflicts.rs` checks against the lane geometry.
//!
//! Used to place vehicles at insertion (`departPos` from a distance to the junction box) and to
//! build each vehicle's world polyline: incoming lane, the internal junction lanes SUMO really
//! drives, outgoing lane.

use crate::error::FileError;
use crate::core::units::{Meters, Point2};
use quick_xml::events::{BytesStart, Event};
use std::collections::HashMap;
use std::path::Path;

/// Why a network could not be read or does not have what a scenario needs.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The file could not be read, or the XML is malformed or an attribute is missing / not a
    /// number.
    #[error(transparent)]
    File(#[from] crate::error::FileError),
    /// A lane or connection the scenario needs is not in the network.
    #[error("network: {0}")]
    Missing(String),
}

/// One lane of the network.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    /// SUMO lane id, e.g. `north_in_0` or `:C_1_0`.
    pub id: String,
    /// Lane length as SUMO uses it for positions, in metres.
    pub length: Meters,
    /// Lane width, in metres.
    pub width: Meters,
    /// Centre-line polyline in network coordinates.
    pub shape: Vec<Point2>,
    /// Speed limit, in metres per second (SUMO's `speed`; on internal lanes netconvert lowers it
    /// for the turn's curvature); infinite when the file gives none.
    pub speed: f64,
}

/// A lane-to-lane connection (`<connection>` element).
#[derive(Debug, Clone, PartialEq)]
pub struct Connection {
    /// Edge the connection starts on (may be internal, `:C_2`).
    pub from: String,
    /// Edge it leads to.
    pub to: String,
    /// Lane index on `from`.
    pub from_lane: u32,
    /// Lane index on `to`.
    pub to_lane: u32,
    /// The internal lane driven on the way, if any.
    pub via: Option<String>,
    /// The traffic light controlling it (`tl`), if any.
    pub tl: Option<String>,
    /// Its index in that traffic light's phase states (`linkIndex`), if controlled.
    pub link_index: Option<usize>,
}

/// One `<request>` row of a junction's right-of-way logic: link `index` and, per other link,
/// whether it is a foe and whether this link must yield to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The link index (SUMO's request index).
    pub index: usize,
    /// SUMO's `response` bit string (the last character is link 0).
    pub response: String,
    /// SUMO's `foes` bit string (the last character is link 0).
    pub foes: String,
    /// Whether the link continues to an internal junction (`cont`).
    pub cont: bool,
}

fn bit(bits: &str, link: usize) -> bool {
    bits.len().checked_sub(link + 1).and_then(|i| bits.as_bytes().get(i)) == Some(&b'1')
}

impl Request {
    /// Whether link `other` is a foe of this one.
    pub fn foe(&self, other: usize) -> bool { bit(&self.foes, other) }
    /// Whether this link must yield to link `other`.
    pub fn yields_to(&self, other: usize) -> bool { bit(&self.response, other) }
}

/// A junction (`<junction>`, normal or internal).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Junction {
    /// Junction id, e.g. `C` or `:C_12_0`.
    pub id: String,
    /// SUMO's junction type (`priority`, `traffic_light`, `internal`, ...).
    pub kind: String,
    /// Incoming lanes (`incLanes`).
    pub inc_lanes: Vec<String>,
    /// Internal lanes by link index (`intLanes`).
    pub int_lanes: Vec<String>,
    /// The right-of-way logic, by link index.
    pub requests: Vec<Request>,
}

/// One phase of a traffic-light program.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    /// Duration, in seconds.
    pub duration: f64,
    /// One state character per link index (`G` protected green, `g` permissive green, `y`, `r`, ...).
    pub state: String,
}

/// A traffic-light program (`<tlLogic>`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TlLogic {
    /// The traffic light id (the junction it controls).
    pub id: String,
    /// `static`, `actuated`, ...
    pub kind: String,
    /// The phases in cycle order.
    pub phases: Vec<Phase>,
}

/// A parsed network: lanes by id and all connections.
#[derive(Debug, Clone, Default)]
pub struct Network {
    /// Lanes by id (normal and internal).
    pub lanes: HashMap<String, Lane>,
    /// All connections in file order.
    pub connections: Vec<Connection>,
    /// Junctions by id.
    pub junctions: HashMap<String, Junction>,
    /// Traffic-light programs in file order.
    pub tl_logics: Vec<TlLogic>,
}

/// A vehicle's path through the network: the lanes in driving order and the concatenated
/// centre line.
#[derive(Debug, Clone, PartialEq)]
pub struct LanePath {
    /// Lane ids in driving order (incoming, internal…, outgoing).
    pub lanes: Vec<String>,
    /// The world polyline (consecutive duplicate points removed).
    pub polyline: Vec<Point2>,
    /// Cumulative distance along `polyline` at the start of each lane, in metres, measured on the
    /// polyline (not SUMO's lane lengths).
    pub lane_start: Vec<Meters>,
}

fn attr(e: &BytesStart, name: &str) -> Option<String> {
    e.attributes().flatten().find(|a| AsRef::<str>::as_ref(&a.key) == name).map(|a| a.value.into_owned())
}

fn parse_shape(s: &str) -> Option<Vec<Point2>> {
    s.split_whitespace()
        .map(|pair| {
            let mut it = pair.split(',');
            let x = it.next()?.parse::<f64>().ok()?;
            let y = it.next()?.parse::<f64>().ok()?;
            Some(Point2::new(x, y))
        })
        .collect()
}

/// Length of a polyline, in metres.
pub fn polyline_length(p: &[Point2]) -> Meters {
    Meters(p.windows(2).map(|w| w[0].dist(w[1]).0).sum())
}

impl Network {
    /// Read and parse a `.net.xml` file.
    pub fn load(path: &Path) -> Result<Network, NetError> {
        let text = FileError::read(path)?;
        Ok(Network::parse(&text).map_err(|message| FileError::parse(path, message))?)
    }

    /// Parse network XML text. The error names the element and attribute.
    pub fn parse(text: &str) -> Result<Network, String> {
        let mut reader = quick_xml::Reader::from_str(text);
        let mut net = Network::default();
        // the <junction> whose <request> rows are being read
        let mut junction: Option<String> = None;
        loop {
            let ev = reader.read_event().map_err(|e| format!("XML error at byte {}: {e}", reader.buffer_position()))?;
            let is_start = matches!(ev, Event::Start(_));
            match ev {
                Event::End(e) if e.name().as_ref() == "junction" => junction = None,
                Event::Start(e) | Event::Empty(e) => match e.name().as_ref() {
                    "lane" => {
                        let id = attr(&e, "id").ok_or("<lane> without id")?;
                        let num = |n: &str| -> Result<f64, String> {
                            attr(&e, n)
                                .ok_or_else(|| format!("lane {id}: missing {n}"))?
                                .parse::<f64>()
                                .map_err(|_| format!("lane {id}: {n} is not a number"))
                        };
                        let length = Meters(num("length")?);
                        // SUMO omits width when it is the default 3.2 m.
                        let width = Meters(attr(&e, "width").and_then(|w| w.parse().ok()).unwrap_or(3.2));
                        let shape = attr(&e, "shape")
                            .and_then(|s| parse_shape(&s))
                            .filter(|s| s.len() >= 2)
                            .ok_or_else(|| format!("lane {id}: missing or bad shape"))?;
                        let speed = match attr(&e, "speed") {
                            Some(v) => v.parse::<f64>().ok().filter(|v| *v > 0.0).ok_or_else(|| format!("lane {id}: speed is not a positive number"))?,
                            None => f64::INFINITY,
                        };
                        net.lanes.insert(id.clone(), Lane { id, length, width, shape, speed });
                    }
                    "connection" => {
                        let get = |n: &str| attr(&e, n).ok_or_else(|| format!("<connection> without {n}"));
                        let idx = |n: &str| -> Result<u32, String> {
                            get(n)?.parse::<u32>().map_err(|_| format!("<connection> {n} is not an index"))
                        };
                        let link_index = match attr(&e, "linkIndex") {
                            Some(v) => Some(v.parse::<usize>().map_err(|_| "<connection> linkIndex is not an index".to_string())?),
                            None => None,
                        };
                        net.connections.push(Connection {
                            from: get("from")?,
                            to: get("to")?,
                            from_lane: idx("fromLane")?,
                            to_lane: idx("toLane")?,
                            via: attr(&e, "via"),
                            tl: attr(&e, "tl"),
                            link_index,
                        });
                    }
                    "junction" => {
                        let id = attr(&e, "id").ok_or("<junction> without id")?;
                        let list = |n: &str| attr(&e, n).map(|v| v.split_whitespace().map(str::to_string).collect()).unwrap_or_default();
                        let j = Junction { kind: attr(&e, "type").unwrap_or_default(), inc_lanes: list("incLanes"), int_lanes: list("intLanes"), requests: Vec::new(), id: id.clone() };
                        net.junctions.insert(id.clone(), j);
                        if is_start {
                            junction = Some(id);
                        }
                    }
                    "request" => {
                        let jid = junction.as_ref().ok_or("<request> outside a <junction>")?;
                        let get = |n: &str| attr(&e, n).ok_or_else(|| format!("junction {jid}: <request> without {n}"));
                        let index = get("index")?.parse::<usize>().map_err(|_| format!("junction {jid}: <request> index is not an index"))?;
                        let (response, foes) = (get("response")?, get("foes")?);
                        if response.len() != foes.len() || !(response.chars().chain(foes.chars())).all(|c| c == '0' || c == '1') {
                            return Err(format!("junction {jid}: request {index}: response/foes are not bit strings of one length"));
                        }
                        let cont = attr(&e, "cont").as_deref() == Some("1");
                        net.junctions.get_mut(jid).expect("inserted").requests.push(Request { index, response, foes, cont });
                    }
                    "tlLogic" => {
                        let id = attr(&e, "id").ok_or("<tlLogic> without id")?;
                        net.tl_logics.push(TlLogic { id, kind: attr(&e, "type").unwrap_or_default(), phases: Vec::new() });
                    }
                    "phase" => {
                        let tl = net.tl_logics.last_mut().ok_or("<phase> outside a <tlLogic>")?;
                        let state = attr(&e, "state").ok_or_else(|| format!("tlLogic {}: <phase> without state", tl.id))?;
                        let duration = attr(&e, "duration")
                            .and_then(|d| d.parse::<f64>().ok())
                            .ok_or_else(|| format!("tlLogic {}: <phase> duration missing or not a number", tl.id))?;
                        tl.phases.push(Phase { duration, state });
                    }
                    _ => {}
                },
                Event::Eof => break,
                _ => {}
            }
        }
        if net.lanes.is_empty() {
            return Err("no <lane> elements: not a SUMO network".to_string());
        }
        Ok(net)
    }

    /// A lane by id.
    pub fn lane(&self, id: &str) -> Result<&Lane, NetError> {
        self.lanes.get(id).ok_or_else(|| NetError::Missing(format!("no lane {id:?}")))
    }

    /// The lanes a vehicle drives from `from_edge` lane `from_lane` to `to_edge`: the incoming
    /// lane, the chain of internal `via` lanes of the connection, and the outgoing lane.
    pub fn lane_path(&self, from_edge: &str, from_lane: u32, to_edge: &str) -> Result<LanePath, NetError> {
        let first = format!("{from_edge}_{from_lane}");
        self.lane(&first)?;
        let conn = self
            .connections
            .iter()
            .find(|c| c.from == from_edge && c.from_lane == from_lane && c.to == to_edge)
            .ok_or_else(|| NetError::Missing(format!("no connection from {first} to edge {to_edge}")))?;
        let mut lanes = vec![first];
        let to_lane = conn.to_lane;
        let mut via = conn.via.clone();
        let mut guard = 0;
        while let Some(v) = via {
            self.lane(&v)?;
            lanes.push(v.clone());
            // Internal lane ids are `<edge>_<index>`.
            let (edge, idx) = v.rsplit_once('_').ok_or_else(|| NetError::Missing(format!("bad internal lane id {v:?}")))?;
            let idx: u32 = idx.parse().map_err(|_| NetError::Missing(format!("bad internal lane id {v:?}")))?;
            via = self
                .connections
                .iter()
                .find(|c| c.from == edge && c.from_lane == idx && c.to == to_edge)
                .ok_or_else(|| NetError::Missing(format!("internal lane {v} does not lead to {to_edge}")))?
                .via
                .clone();
            guard += 1;
            if guard > 16 {
                return Err(NetError::Missing(format!("internal lane chain to {to_edge} does not end")));
            }
        }
        let last = format!("{to_edge}_{to_lane}");
        self.lane(&last)?;
        lanes.push(last);
        let mut polyline: Vec<Point2> = Vec::new();
        let mut lane_start = Vec::new();
        for id in &lanes {
            let lane = &self.lanes[id];
            let start = polyline_length(&polyline);
            lane_start.push(start);
            for &p in &lane.shape {
                if polyline.last().is_none_or(|q: &Point2| q.dist(p).0 > 1e-9) {
                    polyline.push(p);
                }
            }
        }
        Ok(LanePath { lanes, polyline, lane_start })
    }
}

impl LanePath {
    /// Distance along the polyline of the point where the incoming lane ends (the vehicle enters
    /// the junction), in metres.
    pub fn junction_entry(&self) -> Meters {
        self.lane_start.get(1).copied().unwrap_or(Meters::ZERO)
    }
    /// Distance along the polyline where the outgoing lane begins (the vehicle leaves the
    /// junction), in metres.
    pub fn junction_exit(&self) -> Meters {
        self.lane_start.last().copied().unwrap_or(Meters::ZERO)
    }
    /// Total length, in metres.
    pub fn length(&self) -> Meters { polyline_length(&self.polyline) }
}

impl Network {
    /// The lowest speed limit of `path`'s internal (junction) lanes, in metres per second
    /// (`None`: the path has none, or they give no limit).
    pub fn junction_speed(&self, path: &LanePath) -> Option<f64> {
        let inner = path.lanes.get(1..path.lanes.len().saturating_sub(1))?;
        inner.iter().filter_map(|id| self.lanes.get(id)).map(|l| l.speed).filter(|v| v.is_finite()).min_by(f64::total_cmp)
    }
}

/// The point at distance `s` along a polyline (clamped to its ends) and the heading there
/// (radians, counter-clockwise from east).
pub fn point_at(p: &[Point2], s: Meters) -> (Point2, f64) {
    let mut acc = 0.0;
    for w in p.windows(2) {
        let l = w[0].dist(w[1]).0;
        let h = (w[1].y.0 - w[0].y.0).atan2(w[1].x.0 - w[0].x.0);
        if acc + l >= s.0 {
            let f = if l > 0.0 { ((s.0 - acc) / l).clamp(0.0, 1.0) } else { 0.0 };
            return (Point2::new(w[0].x.0 + f * (w[1].x.0 - w[0].x.0), w[0].y.0 + f * (w[1].y.0 - w[0].y.0)), h);
        }
        acc += l;
    }
    match p {
        [.., a, b] => (*b, (b.y.0 - a.y.0).atan2(b.x.0 - a.x.0)),
        [a] => (*a, 0.0),
        [] => (Point2::default(), 0.0),
    }
}

/// Distance along a polyline of the point of it closest to `q`, in metres (projection).
pub fn project(p: &[Point2], q: Point2) -> Meters {
    let mut best = (f64::INFINITY, 0.0);
    let mut acc = 0.0;
    for w in p.windows(2) {
        let (ax, ay) = (w[0].x.0, w[0].y.0);
        let (dx, dy) = (w[1].x.0 - ax, w[1].y.0 - ay);
        let l2 = dx * dx + dy * dy;
        let f = if l2 > 0.0 { (((q.x.0 - ax) * dx + (q.y.0 - ay) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
        let (px, py) = (ax + f * dx, ay + f * dy);
        let d = (q.x.0 - px).hypot(q.y.0 - py);
        if d < best.0 {
            best = (d, acc + f * l2.sqrt());
        }
        acc += l2.sqrt();
    }
    Meters(best.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const NET: &str = r#"<net>
    <edge id=":C_2" function="internal">
        <lane id=":C_2_0" index="0" speed="2.29" length="0.42" width="0.30" shape="-0.15,0.60 -0.08,0.33 0.00,0.22"/>
    </edge>
    <edge id=":C_12" function="internal">
        <lane id=":C_12_0" index="0" speed="2.29" length="0.73" width="0.30" shape="0.00,0.22 0.09,0.09 0.33,-0.08 0.60,-0.15"/>
    </edge>
    <edge id="north_in" from="north" to="C"><lane id="north_in_0" index="0" speed="13.89" length="2.70" width="0.30" shape="-0.15,3.30 -0.15,0.60"/></edge>
    <edge id="east_out" from="C" to="east"><lane id="east_out_0" index="0" speed="13.89" length="2.70" width="0.30" shape="0.60,-0.15 3.30,-0.15"/></edge>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0" via=":C_2_0" dir="l" state="m"/>
    <connection from=":C_2" to="east_out" fromLane="0" toLane="0" via=":C_12_0" dir="l" state="m"/>
    <connection from=":C_12" to="east_out" fromLane="0" toLane="0" dir="l" state="M"/>
    </net>"#;

    #[test]
    fn left_turn_follows_both_internal_lanes() {
        let net = Network::parse(NET).unwrap();
        let p = net.lane_path("north_in", 0, "east_out").unwrap();
        assert_eq!(p.lanes, vec!["north_in_0", ":C_2_0", ":C_12_0", "east_out_0"]);
        assert_eq!(p.polyline.len(), 2 + 2 + 3 + 1);
        assert!((p.junction_entry().0 - 2.7).abs() < 1e-9);
        let (pt, h) = point_at(&p.polyline, Meters(1.0));
        assert!((pt.y.0 - 2.30).abs() < 1e-9 && (h + std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!((project(&p.polyline, Point2::new(-0.1, 2.3)).0 - 1.0).abs() < 1e-9);
        // The turn's speed: the lowest of the internal lanes' (the approach's 13.89 is not one).
        assert_eq!(net.junction_speed(&p), Some(2.29));
    }

    #[test]
    fn missing_connection_is_named() {
        let net = Network::parse(NET).unwrap();
        let e = net.lane_path("north_in", 0, "west_out").unwrap_err().to_string();
        assert!(e.contains("north_in_0") && e.contains("west_out"), "{e}");
    }

    #[test]
    fn requests_and_programs_are_read() {
        let text = NET.replace(
            "</net>",
            r#"<tlLogic id="C" type="static" programID="0" offset="0"><phase duration="4" state="Gg"/><phase duration="1" state="yy"/></tlLogic>
            <junction id="C" type="traffic_light" incLanes="north_in_0" intLanes=":C_2_0 :C_12_0">
                <request index="0" response="10" foes="10" cont="1"/>
                <request index="1" response="00" foes="01" cont="0"/>
            </junction>
            <junction id=":C_12_0" type="internal" incLanes=":C_2_0" intLanes=""/>
            </net>"#,
        );
        let net = Network::parse(&text).unwrap();
        let c = &net.junctions["C"];
        assert_eq!((c.kind.as_str(), c.int_lanes.len(), c.requests.len()), ("traffic_light", 2, 2));
        // the last character is link 0
        assert!(c.requests[0].foe(1) && c.requests[0].yields_to(1) && !c.requests[0].foe(0) && c.requests[0].cont);
        assert!(c.requests[1].foe(0) && !c.requests[1].yields_to(0) && !c.requests[1].foe(7));
        assert!(net.junctions[":C_12_0"].requests.is_empty());
        assert_eq!(net.tl_logics[0].phases.iter().map(|p| p.state.as_str()).collect::<Vec<_>>(), ["Gg", "yy"]);
        let bad = text.replace(r#"response="00""#, r#"response="0x""#);
        let e = Network::parse(&bad).unwrap_err();
        assert!(e.contains("junction C") && e.contains("request 1"), "{e}");
    }

    #[test]
    fn bad_lane_is_named() {
        let e = Network::parse(r#"<net><lane id="a" length="x" shape="0,0 1,1"/></net>"#).unwrap_err();
        assert!(e.contains("lane a") && e.contains("length"), "{e}");
    }
}
