//! Configuration: which interfaces, which limits.

use serde::{Deserialize, Serialize};

use momastage_piper::{ArmConfig, ArmLimits};
use momastage_tracer::{BaseConfig, BaseLimits};

/// Limits enforced in the driver layer, for every arm and the base.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SafetyConfig {
    /// Applied to every arm and its gripper.
    pub arm: ArmLimits,
    /// Applied to the base.
    pub base: BaseLimits,
}

/// Where an arm or the base is connected.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// A SocketCAN interface such as `can_left` (Linux).
    Socketcan(String),
    /// The simulated device of the same name.
    Simulated,
}

/// One arm of the embodiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmProfile {
    /// Name skills use (`left`, `right`); the gripper has the same name.
    pub name: String,
    /// Where it is.
    pub transport: Transport,
    /// Driver options (limits are overridden by [`SafetyConfig`]).
    #[serde(default)]
    pub driver: ArmConfig,
}

/// The base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseProfile {
    /// Where it is.
    pub transport: Transport,
    /// Driver options (limits are overridden by [`SafetyConfig`]).
    #[serde(default)]
    pub driver: BaseConfig,
}

/// A robot: its arms (each with a gripper), its base, and the safety limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobotConfig {
    /// Arms, in the order the embodiment names them.
    pub arms: Vec<ArmProfile>,
    /// Base.
    pub base: BaseProfile,
    /// Limits.
    pub safety: SafetyConfig,
}

impl RobotConfig {
    /// The Cobot Magic on its usual interfaces: follower arms on `can_left` and `can_right`
    /// (1 Mbit/s), base on `can_base` (500 kbit/s).
    #[must_use]
    pub fn cobot_magic_socketcan() -> Self {
        let arm = |name: &str, iface: &str| ArmProfile {
            name: name.to_owned(),
            transport: Transport::Socketcan(iface.to_owned()),
            driver: ArmConfig {
                name: name.to_owned(),
                ..ArmConfig::default()
            },
        };
        Self {
            arms: vec![arm("left", "can_left"), arm("right", "can_right")],
            base: BaseProfile {
                transport: Transport::Socketcan("can_base".to_owned()),
                driver: BaseConfig::default(),
            },
            safety: SafetyConfig::default(),
        }
    }

    /// The simulated Cobot Magic (the default).
    #[must_use]
    pub fn cobot_magic_simulated() -> Self {
        let mut c = Self::cobot_magic_socketcan();
        for a in &mut c.arms {
            a.transport = Transport::Simulated;
        }
        c.base.transport = Transport::Simulated;
        c
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self::cobot_magic_simulated()
    }
}

/// Options for [`crate::Robot::simulated`].
#[cfg(feature = "sim")]
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimOptions {
    /// The simulation (clock, seed, devices, bus faults).
    pub sim: momastage_sim::CobotMagicConfig,
    /// The robot configuration; its transports are ignored (everything is simulated).
    pub robot: RobotConfig,
    /// Skip arm bring-up (enable + CAN mode) at start.
    pub skip_bring_up: bool,
}
