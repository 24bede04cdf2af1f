//! Leaving the arm safe: hold it at a fresh measured pose, or halt it when feedback is stale
//! or missing. Shared by the client's own calls ([`crate::ArmClient::make_safe`], its `Drop`)
//! and the receive task (its watchdog and its stop hook), which is why it works on a bus and
//! a clock time rather than on the client.
//!
//! * **Hold**: `0x151` (CAN command mode, MOVE J, default speed) then `0x155`-`0x157` with
//!   the measured joints, clamped into the limits. Only with a complete joint reading no
//!   older than [`crate::ArmConfig::feedback_timeout`]; never a default pose. Clamping (not
//!   the limit policy) because a hold commands no motion: refusing it would leave the arm on
//!   its previous course, and a target past the limits would be refused by the firmware too.
//! * **Halt**: no pose is sent. The client's joint streams end, motion commands are refused
//!   with [`crate::ArmError::NoFeedback`] until feedback returns, and the quick e-stop
//!   `0x150 01` goes out when [`crate::ArmConfig::estop_on_silence`] is set.
//! * **Watchdog** (feedback silent for `feedback_timeout`): halt, and first hold the pose last
//!   measured if there is one, which is then at most `feedback_timeout` plus one watchdog
//!   period old: the freshest knowledge of the arm there will be. The arm stops there instead
//!   of finishing its last commanded motion unobserved.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use momastage_can::CanTransport;

use super::{ArmConfig, ArmRole, Shared, lock};
use crate::error::{ArmError, Result};
use crate::protocol::{Codec, Command, EmergencyStop, JointPair, ModeCtrl, MotionCtrl1, MoveMode};

pub use crate::error::HaltCause;

/// What [`crate::ArmClient::make_safe`] did: one of exactly two things, so the enum is
/// closed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SafeOutcome {
    /// The arm was commanded to hold `joints` (rad), measured at `measured_at` (client clock)
    /// within the feedback timeout, after clamping into the limits.
    Held {
        /// The hold target sent.
        joints: [f64; 6],
        /// When the joints it came from were measured.
        measured_at: Duration,
    },
    /// No fresh pose: no pose was sent, joint streams ended, motion is refused until
    /// feedback returns, and the quick e-stop was sent if `estop_sent`.
    Halted {
        /// Why no pose could be held.
        cause: HaltCause,
        /// Whether `0x150 01` went out ([`crate::ArmConfig::estop_on_silence`]).
        estop_sent: bool,
    },
}

/// What the client and its receive task need to leave the arm safe.
#[derive(Clone)]
pub(super) struct Safety {
    pub(super) name: String,
    pub(super) codec: Codec,
    pub(super) config: ArmConfig,
    pub(super) shared: Arc<Mutex<Shared>>,
}

/// Encode `cmd` for arm `arm` and send it on `bus`: the one way the client
/// and its safety layer put a command on the wire.
pub(super) fn send_command(
    arm: &str,
    codec: &Codec,
    bus: &dyn CanTransport,
    cmd: &Command,
) -> Result<()> {
    let frame = codec
        .encode_command(cmd)
        .map_err(|source| ArmError::Protocol {
            arm: arm.to_owned(),
            source,
        })?;
    bus.send(&frame).map_err(|source| ArmError::Transport {
        arm: arm.to_owned(),
        source,
    })
}

impl Safety {
    fn send(&self, bus: &dyn CanTransport, cmd: &Command) -> Result<()> {
        send_command(&self.name, &self.codec, bus, cmd)
    }

    /// The configured default speed, capped by the limit (a configuration value, so never
    /// refused).
    pub(super) fn speed_percent(&self) -> u8 {
        self.config
            .default_speed_percent
            .min(self.config.limits.max_speed_percent)
            .min(100)
    }

    /// `q` clamped into the joint limits; a hold is never refused.
    fn clamp_hold(&self, q: [f64; 6]) -> [f64; 6] {
        let l = &self.config.limits;
        std::array::from_fn(|i| {
            let c = q[i].clamp(l.joint_min[i], l.joint_max[i]);
            if (c - q[i]).abs() > 1e-9 {
                tracing::warn!(
                    arm = %self.name,
                    joint = i + 1,
                    measured = q[i],
                    target = c,
                    "hold target clamped into the joint limits"
                );
            }
            c
        })
    }

    /// Send the hold batch for measured joints `q`; returns the target sent.
    fn send_hold(&self, bus: &dyn CanTransport, q: [f64; 6]) -> Result<[f64; 6]> {
        let q = self.clamp_hold(q);
        self.send(
            bus,
            &Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, self.speed_percent())),
        )?;
        for pair in JointPair::ALL {
            let i = pair.index() * 2;
            self.send(
                bus,
                &Command::JointCtrl {
                    pair,
                    first: q[i],
                    second: q[i + 1],
                },
            )?;
        }
        Ok(q)
    }

    /// End every joint stream of this client; when this returns none is mid-batch.
    fn end_streams(sh: &mut Shared) {
        for s in sh.streams.drain(..).filter_map(|w| w.upgrade()) {
            s.halt();
        }
    }

    fn not_commandable(&self) -> Option<ArmError> {
        (self.config.role == ArmRole::Leader).then(|| ArmError::NotReady {
            arm: self.name.clone(),
            reason: "a leader arm ignores control frames".into(),
        })
    }

    /// The measured joints if a complete reading is at most `feedback_timeout` old at `now`.
    fn fresh_joints(&self, now: Duration) -> std::result::Result<([f64; 6], Duration), HaltCause> {
        let sh = lock(&self.shared);
        match sh.state.joints_at {
            Some(at) if now.saturating_sub(at) <= self.config.feedback_timeout => {
                Ok((sh.state.joints, at))
            }
            Some(at) => Err(HaltCause::Stale { since: at }),
            None => Err(HaltCause::NeverHeard),
        }
    }

    /// Hold the arm at its fresh measured pose, or halt it. Joint streams end either way
    /// (they would override the hold).
    pub(super) fn make_safe(&self, bus: &dyn CanTransport, now: Duration) -> Result<SafeOutcome> {
        if let Some(e) = self.not_commandable() {
            return Err(e);
        }
        Self::end_streams(&mut lock(&self.shared));
        match self.fresh_joints(now) {
            Ok((q, measured_at)) => {
                let joints = self.send_hold(bus, q)?;
                tracing::info!(arm = %self.name, ?joints, "holding the measured pose");
                Ok(SafeOutcome::Held {
                    joints,
                    measured_at,
                })
            }
            Err(cause) => self.halt(bus, cause),
        }
    }

    /// Halt without sending a pose: latch `cause`, end the streams, e-stop if configured.
    pub(super) fn halt(&self, bus: &dyn CanTransport, cause: HaltCause) -> Result<SafeOutcome> {
        {
            let mut sh = lock(&self.shared);
            sh.halted = Some(cause);
            Self::end_streams(&mut sh);
        }
        let estop_sent = self.config.estop_on_silence;
        if estop_sent {
            self.send(
                bus,
                &Command::MotionCtrl1(MotionCtrl1::estop(EmergencyStop::Stop)),
            )?;
        }
        tracing::warn!(
            arm = %self.name,
            %cause,
            estop_sent,
            "arm halted: motion commands refused until fresh feedback"
        );
        Ok(SafeOutcome::Halted { cause, estop_sent })
    }

    /// The watchdog's action when feedback has just fallen silent (last frame at `since`):
    /// hold the pose last measured, if a complete one exists, then halt. Runs in the receive
    /// task; failures are logged.
    pub(super) fn on_silence(&self, bus: &dyn CanTransport, since: Duration) {
        if self.not_commandable().is_some() {
            return;
        }
        let last = {
            let mut sh = lock(&self.shared);
            // End the streams before the hold so none overrides it.
            Self::end_streams(&mut sh);
            sh.state.joints_at.map(|_| sh.state.joints)
        };
        if let Some(q) = last {
            match self.send_hold(bus, q) {
                Ok(joints) => tracing::warn!(
                    arm = %self.name,
                    ?joints,
                    "arm silent: holding the last measured pose"
                ),
                Err(e) => tracing::error!(
                    arm = %self.name,
                    error = %e,
                    "arm silent: sending the hold failed"
                ),
            }
        }
        if let Err(e) = self.halt(bus, HaltCause::Stale { since }) {
            tracing::error!(arm = %self.name, error = %e, "arm silent: sending the emergency stop failed");
        }
    }

    /// The receive task ended (panic, closed transport) while the client was still in use:
    /// hold a fresh pose if there is one, and halt in any case (no feedback will come).
    pub(super) fn on_receive_end(&self, bus: &dyn CanTransport, now: Duration) {
        if self.not_commandable().is_some() {
            return;
        }
        tracing::error!(arm = %self.name, "arm receive task ended: making the arm safe");
        Self::end_streams(&mut lock(&self.shared));
        if let Ok((q, _)) = self.fresh_joints(now)
            && let Err(e) = self.send_hold(bus, q)
        {
            tracing::error!(arm = %self.name, error = %e, "holding the arm failed");
        }
        if let Err(e) = self.halt(bus, HaltCause::ReceiveTaskEnded) {
            tracing::error!(arm = %self.name, error = %e, "sending the emergency stop failed");
        }
    }
}
