//! What `--record DIR` writes: poses, commands and events as CSV, and a rosbag2 of every topic.

use super::*;

pub(super) struct Recorder {
    pub(super) poses: csv::Writer<std::fs::File>,
    pub(super) commands: csv::Writer<std::fs::File>,
    pub(super) events: csv::Writer<std::fs::File>,
    pub(super) bag: BagWriter,
}

/// The rosbag2 folder inside the record directory.
pub const BAG_DIR: &str = "bag";

/// Every topic the bridge reads and writes, with its type (the bag's channels).
pub fn bag_topics(cfg: &LabConfig) -> Vec<(String, MsgType)> {
    let mut v = Vec::new();
    for c in &cfg.cars {
        v.push((c.pose_topic.clone(), MsgType::PoseStamped));
        v.push((c.command_topic.clone(), MsgType::AckermannDriveStamped));
        v.push((c.path_topic.clone(), MsgType::Path));
    }
    v.push((cfg.estop_topic.clone(), MsgType::Bool));
    v
}

impl Recorder {
    pub(super) fn open(dir: &std::path::Path, cfg: &LabConfig) -> Result<Recorder, BridgeError> {
        let err = |p: &std::path::Path, e: &dyn std::fmt::Display| BridgeError::Record { path: p.display().to_string(), reason: e.to_string() };
        std::fs::create_dir_all(dir).map_err(|e| err(dir, &e))?;
        // A bag of an earlier run in the same directory is replaced, as the CSVs are.
        let bag_dir = dir.join(BAG_DIR);
        if bag_dir.exists() {
            for f in [crate::bridge::bag::MCAP_FILE, "metadata.yaml"] {
                let p = bag_dir.join(f);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| err(&p, &e))?;
                }
            }
            std::fs::remove_dir(&bag_dir).map_err(|e| err(&bag_dir, &format!("{e} (not a bag of ceim-bridge?)")))?;
        }
        let bag = BagWriter::create(&bag_dir, &bag_topics(cfg)).map_err(|e| err(&bag_dir, &e))?;
        let open = |name: &str, header: &[&str]| -> Result<csv::Writer<std::fs::File>, BridgeError> {
            let p = dir.join(name);
            let mut w = csv::Writer::from_path(&p).map_err(|e| err(&p, &e))?;
            w.write_record(header).map_err(|e| err(&p, &e))?;
            Ok(w)
        };
        Ok(Recorder {
            poses: open("poses.csv", &["t_s", "car", "x_m", "y_m", "heading_rad", "speed_mps", "along_m"])?,
            commands: open("commands.csv", &["t_s", "car", "speed_mps", "steer_rad", "mode", "cause"])?,
            events: open("events.csv", &["t_s", "event"])?,
            bag,
        })
    }
    pub(super) fn flush(&mut self) -> Result<(), String> {
        self.poses.flush().map_err(|e| e.to_string())?;
        self.commands.flush().map_err(|e| e.to_string())?;
        self.events.flush().map_err(|e| e.to_string())?;
        self.bag.flush().map_err(|e| e.to_string())
    }
}

/// One row of `poses.csv` / `commands.csv`: the time and the car, then `values` to 4 decimals,
/// then `tail` as it is.
pub(super) fn csv_row(t: f64, car: &str, values: &[f64], tail: &[&str]) -> Vec<String> {
    let mut row = vec![format!("{t:.4}"), car.to_string()];
    row.extend(values.iter().map(|v| format!("{v:.4}")));
    row.extend(tail.iter().map(|s| s.to_string()));
    row
}
