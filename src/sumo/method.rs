//! The methods that can drive the SUMO crossroad: the planner methods of `core::baselines`
//! (the IM plans, the supervisor executes) and SUMO's own junction control on the net variants
//! of `scripts/build-net-variants` (no IM at all). One typed id, so that `--help` lists them
//! (clap `ValueEnum`) and no code compares method names as strings.
//!
//! `MajorRoad` is here too (re-exported as `config::MajorRoad`): this module imports nothing of
//! the crate, so `config` can use the method id without a cycle.

use serde::{Deserialize, Serialize};

/// Which road of the crossroad is the major one for SUMO's own junction control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MajorRoad {
    /// East and west have priority (`sumo-nets/<scale>/crossroad.net.xml`).
    #[default]
    #[serde(rename = "east-west")]
    EastWest,
    /// North and south have priority (`crossroad-major_ns*.net.xml`).
    #[serde(rename = "north-south")]
    NorthSouth,
}

/// A method id; [`MethodId::name`] is its name in files and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MethodId {
    /// Correlated equilibrium (ours).
    Ce,
    /// First come, first served reservation (AIM-style).
    Fcfs,
    /// Nash equilibrium by iterated best response (the Algames stand-in).
    Ne,
    /// Observed right of way (the second waits before its conflict zone) + speed QP.
    Mpc,
    /// SUMO's own priority junction.
    SumoPriority,
    /// SUMO's right-before-left junction.
    SumoRightBeforeLeft,
    /// SUMO's all-way stop.
    SumoAllwayStop,
    /// SUMO's static signal program.
    SumoTlsStatic,
    /// SUMO's actuated signal program.
    SumoTlsActuated,
}

/// An unknown method name (the error names the known ones).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method {0:?} (known: {known})", known = MethodId::ALL.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "))]
pub struct UnknownMethod(pub String);

impl MethodId {
    /// Every method, in the order of `--help` and of `ceim compare`'s default.
    pub const ALL: [MethodId; 9] = [
        MethodId::Ce,
        MethodId::Fcfs,
        MethodId::Ne,
        MethodId::Mpc,
        MethodId::SumoPriority,
        MethodId::SumoRightBeforeLeft,
        MethodId::SumoAllwayStop,
        MethodId::SumoTlsStatic,
        MethodId::SumoTlsActuated,
    ];

    /// The name (`ce`, `sumo-priority`, ...), as in `summary.json` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            MethodId::Ce => "ce",
            MethodId::Fcfs => "fcfs",
            MethodId::Ne => "ne",
            MethodId::Mpc => "mpc",
            MethodId::SumoPriority => "sumo-priority",
            MethodId::SumoRightBeforeLeft => "sumo-right-before-left",
            MethodId::SumoAllwayStop => "sumo-allway-stop",
            MethodId::SumoTlsStatic => "sumo-tls-static",
            MethodId::SumoTlsActuated => "sumo-tls-actuated",
        }
    }

    /// SUMO's own junction control (no planner; the vehicles stay under SUMO's speed mode).
    pub fn is_sumo(self) -> bool { self.net_variant().is_some() }

    /// For a `sumo-*` method: the suffix of its net variant and whether the variant has a major
    /// road (`[sumo] major_road` then selects it); `None` for the planner methods.
    pub fn net_variant(self) -> Option<(&'static str, bool)> {
        match self {
            MethodId::SumoPriority => Some(("", true)),
            MethodId::SumoRightBeforeLeft => Some(("-right_before_left", false)),
            MethodId::SumoAllwayStop => Some(("-allway_stop", false)),
            MethodId::SumoTlsStatic => Some(("-tls_static", true)),
            MethodId::SumoTlsActuated => Some(("-tls_actuated", true)),
            MethodId::Ce | MethodId::Fcfs | MethodId::Ne | MethodId::Mpc => None,
        }
    }

    /// The net of a `sumo-*` method: the scenario's net (`<stem>.net.xml`, a priority junction
    /// with the east-west road major) or its variant next to it, `<stem>-<variant>.net.xml`; with
    /// the north-south road major `<stem>-major_ns.net.xml` for `sumo-priority` and
    /// `<stem>-major_ns-<variant>.net.xml` for the signal programs (right-before-left and all-way
    /// stop have no major road). `None` for planner methods. Built by `scripts/build-net-variants`.
    pub fn variant_net(self, net: &std::path::Path, major: MajorRoad) -> Option<std::path::PathBuf> {
        let (variant, has_major) = self.net_variant()?;
        let major = if has_major && major == MajorRoad::NorthSouth { "-major_ns" } else { "" };
        if variant.is_empty() && major.is_empty() {
            return Some(net.to_path_buf());
        }
        let name = net.file_name()?.to_string_lossy();
        let stem = name.strip_suffix(".net.xml").unwrap_or(&name);
        Some(net.with_file_name(format!("{stem}{major}{variant}.net.xml")))
    }
}

impl std::str::FromStr for MethodId {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<MethodId, UnknownMethod> { MethodId::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownMethod(s.to_string())) }
}

impl std::fmt::Display for MethodId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { f.write_str(self.name()) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn names_round_trip_and_match_clap_and_serde() {
        for m in MethodId::ALL {
            assert_eq!(m.name().parse::<MethodId>(), Ok(m));
            assert_eq!(m.to_possible_value().unwrap().get_name(), m.name());
            assert_eq!(serde_json::to_value(m).unwrap(), serde_json::Value::String(m.name().into()));
            assert_eq!(m.is_sumo(), m.name().starts_with("sumo-"));
        }
        assert_eq!(MethodId::value_variants(), &MethodId::ALL[..]);
        let e = "foo".parse::<MethodId>().unwrap_err().to_string();
        assert!(e.contains("\"foo\"") && e.contains("sumo-tls-actuated"), "{e}");
    }

    #[test]
    fn variant_nets() {
        let net = std::path::Path::new("n/road.net.xml");
        assert_eq!(MethodId::Ce.variant_net(net, MajorRoad::EastWest), None);
        assert_eq!(MethodId::SumoPriority.variant_net(net, MajorRoad::EastWest).unwrap(), net);
        assert_eq!(MethodId::SumoPriority.variant_net(net, MajorRoad::NorthSouth).unwrap(), std::path::Path::new("n/road-major_ns.net.xml"));
        assert_eq!(MethodId::SumoAllwayStop.variant_net(net, MajorRoad::NorthSouth).unwrap(), std::path::Path::new("n/road-allway_stop.net.xml"));
        assert_eq!(MethodId::SumoTlsStatic.variant_net(net, MajorRoad::NorthSouth).unwrap(), std::path::Path::new("n/road-major_ns-tls_static.net.xml"));
    }
}
