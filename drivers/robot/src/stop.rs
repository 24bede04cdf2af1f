//! What making the robot safe did, device by device: the report of [`crate::Robot::safe_stop`],
//! [`crate::Arm::make_safe`] and [`crate::Base::make_safe`].
//!
//! Not `#[must_use]`: a caller on an error path may well ignore it, because every failure is
//! also logged (`tracing::error!`) where it happens.

use std::fmt;
use std::time::Duration;

use momastage_piper::HaltCause;

use crate::error::RobotError;

/// Which device a [`DeviceStop`] is about.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Device {
    /// The mobile base.
    Base,
    /// The arm of this name (`left`, `right`).
    Arm(String),
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Base => f.write_str("base"),
            Self::Arm(name) => write!(f, "arm {name}"),
        }
    }
}

/// What making one device safe did.
#[derive(Debug)]
#[non_exhaustive]
pub enum StopOutcome {
    /// The base was commanded to zero velocity: a zero frame went out at once, and the
    /// stream keeps sending zero.
    BaseStopped,
    /// The arm was commanded to hold `joints` (rad), the pose it reported `age` ago (within
    /// its feedback timeout), clamped into its limits.
    ArmHeld {
        /// The hold target sent.
        joints: [f64; 6],
        /// Age of the joint reading it came from, on the robot's clock.
        age: Duration,
    },
    /// The arm's feedback was stale or missing, so no pose was sent: it is halted (its
    /// joint streams ended, motion commands are refused until fresh feedback arrives) and
    /// the quick e-stop went out if `estop_sent` (the arm's `estop_on_silence`).
    ArmHalted {
        /// Why no pose could be held.
        cause: HaltCause,
        /// Whether `0x150 01` was sent.
        estop_sent: bool,
    },
    /// Making the device safe failed (typically the transport); already logged.
    Failed(RobotError),
}

impl StopOutcome {
    /// Whether this is [`StopOutcome::Failed`].
    #[must_use]
    pub fn is_failure(&self) -> bool {
        matches!(self, Self::Failed(_))
    }
}

impl fmt::Display for StopOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BaseStopped => f.write_str("stopped"),
            Self::ArmHeld { age, .. } => write!(
                f,
                "held at the pose measured {:.1} ms ago",
                age.as_secs_f64() * 1e3
            ),
            Self::ArmHalted { cause, estop_sent } => {
                write!(f, "halted ({cause})")?;
                if *estop_sent {
                    f.write_str(", emergency stop sent")?;
                }
                Ok(())
            }
            Self::Failed(e) => write!(f, "failed: {e}"),
        }
    }
}

/// One device's entry in a [`SafeStopReport`].
#[derive(Debug)]
pub struct DeviceStop {
    /// The device.
    pub device: Device,
    /// What was done.
    pub outcome: StopOutcome,
}

/// What [`crate::Robot::safe_stop`] did, one entry per device: the base first, then the
/// arms in the robot's order.
#[derive(Debug, Default)]
pub struct SafeStopReport {
    /// Every device, in the order they were made safe.
    pub devices: Vec<DeviceStop>,
}

impl SafeStopReport {
    /// The entries that failed.
    pub fn failures(&self) -> impl Iterator<Item = &DeviceStop> {
        self.devices.iter().filter(|d| d.outcome.is_failure())
    }

    /// Whether no device failed. A halted arm is not a failure: it was made as safe as its
    /// feedback allows.
    #[must_use]
    pub fn all_succeeded(&self) -> bool {
        self.failures().next().is_none()
    }

    /// The outcome for `device`, if it is part of the report.
    #[must_use]
    pub fn outcome(&self, device: &Device) -> Option<&StopOutcome> {
        self.devices
            .iter()
            .find(|d| &d.device == device)
            .map(|d| &d.outcome)
    }
}

impl fmt::Display for SafeStopReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.devices.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{}: {}", d.device, d.outcome)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use momastage_piper::ArmError;

    use super::*;

    #[test]
    fn a_report_names_each_device_and_finds_failures() {
        let report = SafeStopReport {
            devices: vec![
                DeviceStop {
                    device: Device::Base,
                    outcome: StopOutcome::BaseStopped,
                },
                DeviceStop {
                    device: Device::Arm("left".into()),
                    outcome: StopOutcome::ArmHalted {
                        cause: HaltCause::NeverHeard,
                        estop_sent: true,
                    },
                },
                DeviceStop {
                    device: Device::Arm("right".into()),
                    outcome: StopOutcome::Failed(RobotError::Arm(ArmError::NotReady {
                        arm: "right".into(),
                        reason: "a leader arm ignores control frames".into(),
                    })),
                },
            ],
        };
        assert!(!report.all_succeeded());
        let failed: Vec<&Device> = report.failures().map(|d| &d.device).collect();
        assert_eq!(failed, [&Device::Arm("right".into())]);
        assert!(matches!(
            report.outcome(&Device::Base),
            Some(StopOutcome::BaseStopped)
        ));
        assert!(report.outcome(&Device::Arm("middle".into())).is_none());
        assert_eq!(
            report.to_string(),
            "base: stopped; arm left: halted (no joint feedback received yet), emergency stop \
             sent; arm right: failed: arm right: a leader arm ignores control frames"
        );
        assert!(SafeStopReport::default().all_succeeded());
    }
}
