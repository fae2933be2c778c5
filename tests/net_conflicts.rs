//! The right of way of every net in `sumo-nets/` against its own lane geometry.
//!
//! For every pair of movements through junction `C` (links from different incoming lanes), the
//! expected conflict is derived from the internal lanes SUMO drives: two paths conflict when
//! their centre lines come closer than the vehicles' width anywhere ((w_a + w_b)/2 with the
//! widest vehicle type of the scenarios on that scale), or when they merge onto the same exit
//! lane. That must be exactly the net's `<request>` foe relation (SUMO checks junction
//! collisions only between foes), every conflict must have a link that yields, and a
//! traffic-light program must never give two conflicting links a protected green (`G`) at once,
//! a permissive green (`g`) must yield to every conflicting green. The major-road variants
//! (`[sumo] major_road`) are checked for whose right of way and which phase comes first.

mod support;
use support::{root};
use ceim::config::Scenario;
use ceim::core::units::Point2;
use ceim::sumo::net::{Junction, Network};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every `.net.xml` under `sumo-nets/<scale>/`, by scale.
fn nets() -> BTreeMap<String, Vec<PathBuf>> {
    let mut out: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for d in std::fs::read_dir(root().join("sumo-nets")).unwrap().flatten() {
        if !d.path().is_dir() {
            continue;
        }
        let scale = d.file_name().to_string_lossy().to_string();
        for f in std::fs::read_dir(d.path()).unwrap().flatten() {
            if f.file_name().to_string_lossy().ends_with(".net.xml") {
                out.entry(scale.clone()).or_default().push(f.path());
            }
        }
    }
    for v in out.values_mut() {
        v.sort();
    }
    out
}

/// The widest vehicle type of the repository's scenarios on each scale (by the directory of
/// their net), in metres.
fn widths() -> BTreeMap<String, f64> {
    let mut out: BTreeMap<String, f64> = BTreeMap::new();
    for dir in ["scenarios/paper", "scenarios/road"] {
        for f in std::fs::read_dir(root().join(dir)).unwrap().flatten() {
            let s = Scenario::load(&f.path()).unwrap_or_else(|e| panic!("{e}"));
            let scale = s.sumo.net.parent().and_then(Path::file_name).unwrap().to_string_lossy().to_string();
            let w = s.vtypes.values().map(|v| v.width_m.0).fold(0.0, f64::max);
            let e = out.entry(scale).or_insert(0.0);
            *e = e.max(w);
        }
    }
    out
}

fn seg_point(p: Point2, a: Point2, b: Point2) -> f64 {
    let (dx, dy) = (b.x.0 - a.x.0, b.y.0 - a.y.0);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 { (((p.x.0 - a.x.0) * dx + (p.y.0 - a.y.0) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (p.x.0 - a.x.0 - t * dx).hypot(p.y.0 - a.y.0 - t * dy)
}

fn seg_seg(p: Point2, q: Point2, a: Point2, b: Point2) -> f64 {
    let cross = |o: Point2, u: Point2, v: Point2| (u.x.0 - o.x.0) * (v.y.0 - o.y.0) - (u.y.0 - o.y.0) * (v.x.0 - o.x.0);
    let (d1, d2, d3, d4) = (cross(a, b, p), cross(a, b, q), cross(p, q, a), cross(p, q, b));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    seg_point(p, a, b).min(seg_point(q, a, b)).min(seg_point(a, p, q)).min(seg_point(b, p, q))
}

/// Smallest distance between two polylines, in metres.
fn distance(a: &[Point2], b: &[Point2]) -> f64 {
    let mut d = f64::INFINITY;
    for s in a.windows(2) {
        for t in b.windows(2) {
            d = d.min(seg_seg(s[0], s[1], t[0], t[1]));
        }
    }
    d
}

/// One movement through junction C.
struct Link {
    from_lane: String,
    to_lane: String,
    /// The internal lanes' centre line.
    path: Vec<Point2>,
    name: String,
}

/// The movements of junction C by link index (`intLanes[k]` is one of link k's internal lanes).
fn links(net: &Network, c: &Junction, file: &Path) -> Vec<Link> {
    let mut out = Vec::new();
    for (k, int_lane) in c.int_lanes.iter().enumerate() {
        let found = net.connections.iter().filter(|x| !x.from.starts_with(':') && x.via.is_some()).find_map(|x| {
            let p = net.lane_path(&x.from, x.from_lane, &x.to).ok()?;
            p.lanes.contains(int_lane).then_some((x, p))
        });
        let (conn, p) = found.unwrap_or_else(|| panic!("{}: link {k}: no connection drives {int_lane}", file.display()));
        if let Some(i) = conn.link_index {
            assert_eq!(i, k, "{}: {} -> {}: linkIndex {i}, but {int_lane} is intLanes[{k}]", file.display(), conn.from, conn.to);
        }
        let inner = &p.lanes[1..p.lanes.len() - 1];
        let mut path: Vec<Point2> = Vec::new();
        for id in inner {
            path.extend(net.lanes[id].shape.iter().copied());
        }
        out.push(Link {
            from_lane: p.lanes[0].clone(),
            to_lane: p.lanes.last().unwrap().clone(),
            path,
            name: format!("{k} ({} -> {})", conn.from, conn.to),
        });
    }
    out
}

/// The expected conflicts of junction C from the geometry, as (i, j, why) for i < j.
fn geometric_conflicts(links: &[Link], width: f64) -> BTreeMap<(usize, usize), String> {
    let mut out = BTreeMap::new();
    for i in 0..links.len() {
        for j in i + 1..links.len() {
            let (a, b) = (&links[i], &links[j]);
            if a.from_lane == b.from_lane {
                continue; // one after the other from the same lane: no crossing
            }
            let d = distance(&a.path, &b.path);
            if a.to_lane == b.to_lane {
                out.insert((i, j), format!("merge onto {}", a.to_lane));
            } else if d < width - 1e-9 {
                out.insert((i, j), format!("centre lines {d:.3} m apart < {width} m"));
            }
        }
    }
    out
}

fn load(file: &Path) -> (Network, Junction) {
    let net = Network::load(file).unwrap_or_else(|e| panic!("{e}"));
    let c = net.junctions.get("C").unwrap_or_else(|| panic!("{}: no junction C", file.display())).clone();
    assert_eq!(c.requests.len(), c.int_lanes.len(), "{}: one request per link", file.display());
    for (k, r) in c.requests.iter().enumerate() {
        assert_eq!(r.index, k, "{}: requests out of order", file.display());
        assert_eq!(r.foes.len(), c.requests.len(), "{}: request {k}: bit strings", file.display());
    }
    (net, c)
}

#[test]
fn foes_are_the_geometric_conflicts_on_every_net() {
    let widths = widths();
    let nets = nets();
    assert!(nets.contains_key("lab") && nets.contains_key("road"), "{nets:?}");
    let mut checked = 0;
    for (scale, files) in &nets {
        let w = *widths.get(scale).unwrap_or_else(|| panic!("no scenario drives on sumo-nets/{scale}"));
        for file in files {
            let (net, c) = load(file);
            let links = links(&net, &c, file);
            assert_eq!(links.len(), 12, "{}: four approaches × (right, straight, left)", file.display());
            let expected = geometric_conflicts(&links, w);
            let mut wrong = Vec::new();
            for i in 0..links.len() {
                for j in i + 1..links.len() {
                    let (ri, rj) = (&c.requests[i], &c.requests[j]);
                    assert_eq!(ri.foe(j), rj.foe(i), "{}: foes not symmetric for {} and {}", file.display(), links[i].name, links[j].name);
                    if links[i].from_lane == links[j].from_lane {
                        continue;
                    }
                    let why = expected.get(&(i, j));
                    if why.is_some() != ri.foe(j) {
                        wrong.push(format!("{} × {}: geometry {:?}, net foes {}", links[i].name, links[j].name, why, ri.foe(j)));
                    }
                    if why.is_some() && c.kind != "traffic_light" && !(ri.yields_to(j) || rj.yields_to(i)) {
                        wrong.push(format!("{} × {} ({}): no link yields", links[i].name, links[j].name, why.unwrap()));
                    }
                }
            }
            assert!(wrong.is_empty(), "{} (vehicle width {w} m):\n{}", file.display(), wrong.join("\n"));
            // The opposite left turns (the case SUMO's own geometry test misses at lab scale).
            let left = |a: &str| links.iter().position(|l| l.from_lane == format!("{a}_in_0") && l.name.contains(&format!("-> {}_out", match a { "north" => "east", "east" => "south", "south" => "west", _ => "north" }))).unwrap();
            assert!(c.requests[left("north")].foe(left("south")) && c.requests[left("east")].foe(left("west")), "{}: opposite left turns", file.display());
            checked += 1;
        }
    }
    assert!(checked >= 16, "{checked} nets");
}

#[test]
fn signal_programs_never_give_conflicting_protected_greens() {
    let widths = widths();
    let mut programs = 0;
    for (scale, files) in nets() {
        for file in files {
            let (net, c) = load(&file);
            if c.kind != "traffic_light" {
                assert!(net.tl_logics.is_empty(), "{}: a program but junction C is {}", file.display(), c.kind);
                continue;
            }
            let links = links(&net, &c, &file);
            let conflicts = geometric_conflicts(&links, widths[&scale]);
            let tl = net.tl_logics.iter().find(|t| t.id == "C").unwrap_or_else(|| panic!("{}: no program for C", file.display()));
            let mut served = vec![false; links.len()];
            for p in &tl.phases {
                assert_eq!(p.state.len(), links.len(), "{}: phase {}", file.display(), p.state);
                let s = p.state.as_bytes();
                for (k, ch) in s.iter().enumerate() {
                    served[k] |= matches!(ch, b'G' | b'g');
                }
                for &(i, j) in conflicts.keys() {
                    let (a, b) = (s[i], s[j]);
                    let green = |x: u8| x == b'G' || x == b'g';
                    if !(green(a) && green(b)) {
                        continue;
                    }
                    assert!(!(a == b'G' && b == b'G'), "{}: phase {}: conflicting {} and {} both protected green", file.display(), p.state, links[i].name, links[j].name);
                    for k in [i, j] {
                        // SUMO's permissive left waits at its internal junction, inside the box, in
                        // the way of the opposite left turn (sumo-nets/README.md)
                        assert!(s[k] != b'g' || !c.requests[k].cont, "{}: phase {}: permissive {} waits inside the box (cont=1)", file.display(), p.state, links[k].name);
                    }
                    let yields = (a == b'g' && c.requests[i].yields_to(j)) || (b == b'g' && c.requests[j].yields_to(i));
                    assert!(yields, "{}: phase {}: permissive {} / {} green together without yielding", file.display(), p.state, links[i].name, links[j].name);
                }
            }
            assert!(served.iter().all(|&x| x), "{}: a link never green: {served:?}", file.display());
            // The major road's approaches are served first.
            let first = tl.phases.iter().find(|p| p.state.contains(['G', 'g'])).unwrap();
            let k = first.state.find(['G', 'g']).unwrap();
            let major_ns = file.to_string_lossy().contains("major_ns");
            let first_from = &links[k].from_lane;
            let ok = if major_ns { first_from.starts_with("north") || first_from.starts_with("south") } else { first_from.starts_with("east") || first_from.starts_with("west") };
            assert!(ok, "{}: first green phase {} serves {first_from}", file.display(), first.state);
            programs += 1;
        }
    }
    assert!(programs >= 8, "{programs} programs");
}

#[test]
fn the_major_road_has_the_right_of_way_on_the_priority_nets() {
    for (_, files) in nets() {
        for file in files {
            let name = file.file_name().unwrap().to_string_lossy().to_string();
            let major_ns = match name.as_str() {
                "crossroad.net.xml" => false,
                "crossroad-major_ns.net.xml" => true,
                _ => continue,
            };
            let (net, c) = load(&file);
            assert_eq!(c.kind, "priority", "{}", file.display());
            let links = links(&net, &c, &file);
            let straight = |a: &str, to: &str| links.iter().position(|l| l.from_lane == format!("{a}_in_0") && l.to_lane == format!("{to}_out_0")).unwrap();
            let (n, e) = (straight("north", "south"), straight("east", "west"));
            let (major, minor) = if major_ns { (n, e) } else { (e, n) };
            assert!(!c.requests[major].yields_to(minor) && c.requests[minor].yields_to(major), "{}: {} must have the right of way over {}", file.display(), links[major].name, links[minor].name);
        }
    }
}
