//! The rosbag2 recording of a run: a bag folder with one MCAP file (the `mcap` crate, no
//! compression) and `metadata.yaml` (rosbag2 metadata version 5, readable by ROS 2 Humble and
//! later, `rosbags`, Foxglove, PlotJuggler). Every message is ROS 2 CDR (little endian, the
//! `cdr-encoding` crate) of the ROS 2 message type, and each channel's schema carries the full
//! message definition (`ros2msg`, dependencies after `MSG:` separators as rosbag2 writes them),
//! so a reader needs no ROS install and no message packages (`ackermann_msgs` included).
//!
//! ROS 1 headers are stored without `seq` (the ROS 2 `std_msgs/msg/Header` has none). Log
//! times are ROS time in nanoseconds: the receipt time of what the bridge reads, the stamp of
//! what it sends.

use super::rosbridge::{AckermannDriveStamped, BoolMsg, Header, MsgType, PathMsg, PoseStamped};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why the bag could not be written.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A file could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{path}: mcap: {source}")]
    Mcap {
        /// The file.
        path: String,
        /// The writer's error.
        #[source]
        source: mcap::McapError,
    },
    /// A message could not be serialised.
    #[error("{topic}: cdr: {source}")]
    Cdr {
        /// The topic.
        topic: String,
        /// The serialiser's error.
        #[source]
        source: cdr_encoding::Error,
    },
    /// A message on a topic the bag was not opened with.
    #[error("{0}: not a topic of this bag")]
    UnknownTopic(String),
}

/// The MCAP file's name inside the bag folder.
pub const MCAP_FILE: &str = "ceim_0.mcap";

const SEP: &str = "\n================================================================================\n";
const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const POSE_STAMPED: &str = "std_msgs/Header header\nPose pose\n";
const DRIVE: &str = "float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\nfloat32 acceleration\nfloat32 jerk\n";
const DRIVE_STAMPED: &str = "std_msgs/Header header\nAckermannDrive drive\n";
const PATH: &str = "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n";
const BOOL: &str = "bool data\n";

/// The ROS 2 type name and full message definition (`ros2msg`) of a message type.
pub fn definition(t: MsgType) -> (&'static str, String) {
    let dep = |name: &str, text: &str| format!("{SEP}MSG: {name}\n{text}");
    let header = dep("std_msgs/Header", HEADER) + &dep("builtin_interfaces/Time", TIME);
    let pose = dep("geometry_msgs/Pose", POSE) + &dep("geometry_msgs/Point", POINT) + &dep("geometry_msgs/Quaternion", QUATERNION);
    match t {
        MsgType::PoseStamped => ("geometry_msgs/msg/PoseStamped", format!("{POSE_STAMPED}{header}{pose}")),
        MsgType::AckermannDriveStamped => {
            ("ackermann_msgs/msg/AckermannDriveStamped", format!("{DRIVE_STAMPED}{header}{}", dep("ackermann_msgs/AckermannDrive", DRIVE)))
        }
        MsgType::Path => ("nav_msgs/msg/Path", format!("{PATH}{header}{}{pose}", dep("geometry_msgs/PoseStamped", POSE_STAMPED))),
        MsgType::Bool => ("std_msgs/msg/Bool", BOOL.to_string()),
    }
}

// The ROS 2 messages as CDR sees them (field order = the definitions above).

#[derive(Serialize)]
struct CTime {
    sec: i32,
    nanosec: u32,
}
#[derive(Serialize)]
struct CHeader<'a> {
    stamp: CTime,
    frame_id: &'a str,
}
#[derive(Serialize)]
struct CPoint {
    x: f64,
    y: f64,
    z: f64,
}
#[derive(Serialize)]
struct CQuaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}
#[derive(Serialize)]
struct CPose {
    position: CPoint,
    orientation: CQuaternion,
}
#[derive(Serialize)]
struct CPoseStamped<'a> {
    header: CHeader<'a>,
    pose: CPose,
}
#[derive(Serialize)]
struct CDrive {
    steering_angle: f32,
    steering_angle_velocity: f32,
    speed: f32,
    acceleration: f32,
    jerk: f32,
}
#[derive(Serialize)]
struct CDriveStamped<'a> {
    header: CHeader<'a>,
    drive: CDrive,
}
#[derive(Serialize)]
struct CPath<'a> {
    header: CHeader<'a>,
    poses: Vec<CPoseStamped<'a>>,
}
#[derive(Serialize)]
struct CBool {
    data: bool,
}

fn c_header(h: &Header) -> CHeader<'_> {
    CHeader { stamp: CTime { sec: h.stamp.secs.clamp(i32::MIN as i64, i32::MAX as i64) as i32, nanosec: h.stamp.nsecs }, frame_id: &h.frame_id }
}

fn c_pose(p: &PoseStamped) -> CPoseStamped<'_> {
    let (a, q) = (p.pose.position, p.pose.orientation);
    CPoseStamped { header: c_header(&p.header), pose: CPose { position: CPoint { x: a.x, y: a.y, z: a.z }, orientation: CQuaternion { x: q.x, y: q.y, z: q.z, w: q.w } } }
}

/// A message the bag can hold.
pub enum BagMsg<'a> {
    /// `geometry_msgs/msg/PoseStamped`.
    Pose(&'a PoseStamped),
    /// `ackermann_msgs/msg/AckermannDriveStamped`.
    Drive(&'a AckermannDriveStamped),
    /// `nav_msgs/msg/Path`.
    Path(&'a PathMsg),
    /// `std_msgs/msg/Bool`.
    Bool(&'a BoolMsg),
}

/// The CDR bytes of a message: the encapsulation header (CDR, little endian) and the body.
pub fn cdr(msg: &BagMsg<'_>) -> Result<Vec<u8>, cdr_encoding::Error> {
    type Le = byteorder::LittleEndian;
    let body = match msg {
        BagMsg::Pose(p) => cdr_encoding::to_vec::<_, Le>(&c_pose(p))?,
        BagMsg::Drive(d) => {
            let v = d.drive;
            let m = CDriveStamped {
                header: c_header(&d.header),
                drive: CDrive { steering_angle: v.steering_angle, steering_angle_velocity: v.steering_angle_velocity, speed: v.speed, acceleration: v.acceleration, jerk: v.jerk },
            };
            cdr_encoding::to_vec::<_, Le>(&m)?
        }
        BagMsg::Path(p) => cdr_encoding::to_vec::<_, Le>(&CPath { header: c_header(&p.header), poses: p.poses.iter().map(c_pose).collect() })?,
        BagMsg::Bool(b) => cdr_encoding::to_vec::<_, Le>(&CBool { data: b.data })?,
    };
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    out.extend(body);
    Ok(out)
}

struct Channel {
    id: u16,
    msg_type: MsgType,
    count: u64,
}

/// An open bag (see the module doc). [`BagWriter::finish`] writes the MCAP summary and
/// `metadata.yaml`; a bag that is never finished has neither.
pub struct BagWriter {
    dir: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<String, Channel>,
    seq: u32,
    bounds: Option<(u64, u64)>,
}

impl BagWriter {
    /// Create the bag folder `dir` (it must not exist yet, as with `ros2 bag record -o`) with
    /// one channel per `(topic, type)`.
    pub fn create(dir: &Path, topics: &[(String, MsgType)]) -> Result<BagWriter, BagError> {
        let io = |p: &Path| {
            let path = p.display().to_string();
            move |source| BagError::Io { path, source }
        };
        std::fs::create_dir(dir).map_err(io(dir))?;
        let file = dir.join(MCAP_FILE);
        let mp = file.display().to_string();
        let mc = |source| BagError::Mcap { path: mp.clone(), source };
        let f = File::create(&file).map_err(io(&file))?;
        let mut w = mcap::WriteOptions::new().profile("ros2").compression(None).create(BufWriter::new(f)).map_err(mc)?;
        let mut schemas: BTreeMap<&'static str, u16> = BTreeMap::new();
        let mut channels = BTreeMap::new();
        for (topic, t) in topics {
            let (name, text) = definition(*t);
            let sid = match schemas.get(name) {
                Some(&id) => id,
                None => {
                    let id = w.add_schema(name, "ros2msg", text.as_bytes()).map_err(mc)?;
                    schemas.insert(name, id);
                    id
                }
            };
            let id = w.add_channel(sid, topic, "cdr", &BTreeMap::new()).map_err(mc)?;
            channels.insert(topic.clone(), Channel { id, msg_type: *t, count: 0 });
        }
        Ok(BagWriter { dir: dir.to_path_buf(), mcap: Some(w), channels, seq: 0, bounds: None })
    }

    /// Messages written so far on `topic`.
    pub fn count(&self, topic: &str) -> u64 { self.channels.get(topic).map_or(0, |c| c.count) }

    /// Write one message on `topic` at ROS time `log_ns` (nanoseconds since the epoch of the
    /// clock, see the module doc).
    pub fn write(&mut self, topic: &str, log_ns: u64, msg: &BagMsg<'_>) -> Result<(), BagError> {
        let ch = self.channels.get_mut(topic).ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        let data = cdr(msg).map_err(|source| BagError::Cdr { topic: topic.to_string(), source })?;
        self.seq = self.seq.wrapping_add(1);
        let header = mcap::records::MessageHeader { channel_id: ch.id, sequence: self.seq, log_time: log_ns, publish_time: log_ns };
        let path = self.dir.join(MCAP_FILE).display().to_string();
        let w = self.mcap.as_mut().ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        w.write_to_known_channel(&header, &data).map_err(|source| BagError::Mcap { path, source })?;
        ch.count += 1;
        self.bounds = Some(self.bounds.map_or((log_ns, log_ns), |(a, b)| (a.min(log_ns), b.max(log_ns))));
        Ok(())
    }

    /// Write out the current chunk (so that a crash loses at most what came after).
    pub fn flush(&mut self) -> Result<(), BagError> {
        let path = self.dir.join(MCAP_FILE).display().to_string();
        match self.mcap.as_mut() {
            Some(w) => w.flush().map_err(|source| BagError::Mcap { path, source }),
            None => Ok(()),
        }
    }

    /// Finish the MCAP file (summary, index) and write `metadata.yaml`.
    pub fn finish(mut self) -> Result<(), BagError> {
        let path = self.dir.join(MCAP_FILE).display().to_string();
        if let Some(mut w) = self.mcap.take() {
            w.finish().map_err(|source| BagError::Mcap { path: path.clone(), source })?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner).map_err(|source| BagError::Io { path, source })?;
        }
        let meta = self.metadata();
        let mp = self.dir.join("metadata.yaml");
        std::fs::write(&mp, meta).map_err(|source| BagError::Io { path: mp.display().to_string(), source })
    }

    /// `metadata.yaml` (rosbag2 version 5).
    fn metadata(&self) -> String {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let duration = end - start;
        let total: u64 = self.channels.values().map(|c| c.count).sum();
        let q = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
        let mut s = String::new();
        s += "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n";
        s += &format!("  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n");
        s += &format!("  message_count: {total}\n  topics_with_message_count:\n");
        for (topic, c) in &self.channels {
            s += &format!(
                "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: {}\n",
                q(topic),
                q(definition(c.msg_type).0),
                c.count
            );
        }
        s += "  compression_format: \"\"\n  compression_mode: \"\"\n";
        s += &format!("  relative_file_paths:\n    - {MCAP_FILE}\n");
        s += &format!(
            "  files:\n    - path: {MCAP_FILE}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n"
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::rosbridge::{AckermannDrive, RosVersion, Stamp};

    #[test]
    fn cdr_layout_of_a_command() {
        let m = AckermannDriveStamped {
            header: Header { seq: 9, stamp: Stamp { secs: 3, nsecs: 5 }, frame_id: "base_link".into(), version: RosVersion::Ros1 },
            drive: AckermannDrive { steering_angle: 0.25, speed: 0.5, ..Default::default() },
        };
        let b = cdr(&BagMsg::Drive(&m)).unwrap();
        // encapsulation, sec, nanosec, string length 10 + "base_link\0", 2 bytes padding to 4,
        // then five float32.
        let mut want = vec![0u8, 1, 0, 0, 3, 0, 0, 0, 5, 0, 0, 0, 10, 0, 0, 0];
        want.extend_from_slice(b"base_link\0");
        want.extend_from_slice(&[0, 0]);
        for f in [0.25f32, 0.0, 0.5, 0.0, 0.0] {
            want.extend_from_slice(&f.to_le_bytes());
        }
        assert_eq!(b, want);
        let (name, def) = definition(MsgType::Path);
        assert_eq!(name, "nav_msgs/msg/Path");
        assert!(def.contains("MSG: geometry_msgs/PoseStamped\n") && def.contains("MSG: builtin_interfaces/Time\n"));
    }
}
