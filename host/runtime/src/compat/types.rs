//! Release 0.1.0's shared types ↔ the newest.
//!
//! The one change of 0.2.0 in `types` is the flag requirement, whose flag
//! became a [`FlagRef`](c::types::FlagRef): a 0.1 requirement names its
//! flag; going the other way (a 0.2 node shown to a 0.1 adapter) a
//! requirement resolved through a receptacle cannot be said in 0.1 and is
//! left out, so such an adapter sees only the named flags.

use super::conv::{Conv, record, variant};
use crate::bindings::skill::momastage::platform as c;
use crate::bindings::v0_1::skill::momastage::platform as o;

variant!(o::types::Term => c::types::Term { Named(x), Param(x) });
variant!(c::types::Term => o::types::Term { Named(x), Param(x) });
variant!(c::types::Occupancy => o::types::Occupancy { Free, Holding(x) });
record!(c::types::GripperState => o::types::GripperState { gripper, occupancy });
record!(c::types::FlagValue => o::types::FlagValue { flag, value });
record!(o::types::FlagValue => c::types::FlagValue { flag, value });
record!(c::types::Placement => o::types::Placement { object, region });
record!(c::types::RobotState => o::types::RobotState { region, grippers, flags, placements });
variant!(o::types::RegionCondition => c::types::RegionCondition { Any, Equals(x), OneOf(x) });
variant!(c::types::RegionCondition => o::types::RegionCondition { Any, Equals(x), OneOf(x) });
variant!(o::types::GripperCondition => c::types::GripperCondition {
    Any, Free, Holding(x), HoldingAny
});
variant!(c::types::GripperCondition => o::types::GripperCondition {
    Any, Free, Holding(x), HoldingAny
});
record!(o::types::GripperRequirement => c::types::GripperRequirement { gripper, condition });
record!(c::types::GripperRequirement => o::types::GripperRequirement { gripper, condition });
variant!(o::types::GripperChange => c::types::GripperChange { Add(x), Sub(x), Clear });
variant!(c::types::GripperChange => o::types::GripperChange { Add(x), Sub(x), Clear });
record!(o::types::GripperDelta => c::types::GripperDelta { gripper, change });
record!(c::types::GripperDelta => o::types::GripperDelta { gripper, change });
record!(o::types::RegionMove => c::types::RegionMove { from, to });
record!(c::types::RegionMove => o::types::RegionMove { from, to });
record!(o::types::Delta => c::types::Delta { region, grippers, flags });
record!(c::types::Delta => o::types::Delta { region, grippers, flags });
variant!(o::types::SkillKind => c::types::SkillKind { Semantic, Action });
variant!(c::types::SkillKind => o::types::SkillKind { Semantic, Action });
variant!(o::types::ParameterKind => c::types::ParameterKind { Object, Region });
variant!(c::types::ParameterKind => o::types::ParameterKind { Object, Region });
record!(o::types::Parameter => c::types::Parameter { name, kind });
record!(c::types::Parameter => o::types::Parameter { name, kind });
record!(o::types::SkillNode => c::types::SkillNode {
    id, kind, description, parameters, precondition, delta, time_budget_ms, successors
});
record!(c::types::SkillNode => o::types::SkillNode {
    id, kind, description, parameters, precondition, delta, time_budget_ms, successors
});
record!(c::types::Argument => o::types::Argument { name, value });
record!(o::types::Argument => c::types::Argument { name, value });
variant!(o::types::FailureKind => c::types::FailureKind {
    Timeout, ForceLimit, GraspMissed, Blocked, PrecedingFailed, Cancelled, Other
});
record!(o::types::Measurement => c::types::Measurement { name, value, unit });
record!(o::types::SuccessReport => c::types::SuccessReport { message, observed });
record!(o::types::Failure => c::types::Failure { kind, message, observed });
variant!(o::types::ImageEncoding => c::types::ImageEncoding { Png, Jpeg, Rgb8 });
variant!(c::types::ImageEncoding => o::types::ImageEncoding { Png, Jpeg, Rgb8 });
record!(o::types::Image => c::types::Image { camera, width, height, encoding, data });
record!(c::types::Image => o::types::Image { camera, width, height, encoding, data });

impl Conv<c::types::Precondition> for o::types::Precondition {
    fn conv(self) -> c::types::Precondition {
        c::types::Precondition {
            region: self.region.conv(),
            grippers: self.grippers.conv(),
            flags: self
                .flags
                .into_iter()
                .map(|f| c::types::FlagRequirement {
                    flag: c::types::FlagRef::Named(f.flag),
                    value: f.value,
                })
                .collect(),
            objects_here: self.objects_here.conv(),
        }
    }
}

impl Conv<o::types::Precondition> for c::types::Precondition {
    fn conv(self) -> o::types::Precondition {
        o::types::Precondition {
            region: self.region.conv(),
            grippers: self.grippers.conv(),
            flags: self
                .flags
                .into_iter()
                .filter_map(|f| match f.flag {
                    c::types::FlagRef::Named(flag) => Some(o::types::FlagRequirement {
                        flag,
                        value: f.value,
                    }),
                    c::types::FlagRef::ReceptacleOf(_) | c::types::FlagRef::ReceptacleHere => None,
                })
                .collect(),
            objects_here: self.objects_here.conv(),
        }
    }
}

// The capability interfaces did not change.
variant!(c::errors::CapabilityError => o::errors::CapabilityError {
    Unavailable(x), Refused(x), InvalidArgument(x), Fault(x), ForceLimit(x), Timeout, Cancelled
});
record!(o::arm::Pose => c::arm::Pose { x, y, z, roll, pitch, yaw });
record!(c::arm::Pose => o::arm::Pose { x, y, z, roll, pitch, yaw });
record!(c::arm::ArmState => o::arm::ArmState {
    positions, velocities, efforts, end_pose, enabled, moving, alarms
});
record!(c::gripper::GripperReading => o::gripper::GripperReading {
    width, effort, moving, max_width
});
record!(c::base::Pose2d => o::base::Pose2d { x, y, theta });
record!(c::base::OdometryReading => o::base::OdometryReading { pose, linear, angular });
record!(o::policy::Observation => c::policy::Observation { instruction, images, proprio });
record!(c::policy::ActionChunk => o::policy::ActionChunk { period_ms, actions });
variant!(o::log::Level => c::log::Level { Trace, Debug, Info, Warn, Error });
