//! One-byte enumerations of the Piper protocol. Every enum keeps values it does not know
//! in `Unknown(raw)`, so decoding never fails on a new firmware's enum value.

macro_rules! byte_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $var:ident = $val:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        #[non_exhaustive]
        pub enum $name {
            $($(#[$vm])* $var,)+
            /// A value not in the protocol reference.
            Unknown(u8),
        }

        impl $name {
            /// Decode a byte.
            #[must_use]
            pub const fn from_byte(b: u8) -> Self {
                match b {
                    $($val => Self::$var,)+
                    other => Self::Unknown(other),
                }
            }

            /// Encode as a byte.
            #[must_use]
            pub const fn to_byte(self) -> u8 {
                match self {
                    $(Self::$var => $val,)+
                    Self::Unknown(b) => b,
                }
            }
        }
    };
}

byte_enum! {
    /// 0x150 B0.
    EmergencyStop { None = 0x00, Stop = 0x01, Resume = 0x02 }
}

byte_enum! {
    /// 0x150 B1, offline trajectory control.
    TrackCtrl {
        Off = 0, PausePlan = 1, Continue = 2, ClearCurrent = 3, ClearAll = 4,
        GetCurrentPlanned = 5, Terminate = 6, Transfer = 7, EndOfTransfer = 8,
    }
}

byte_enum! {
    /// 0x150 B2, drag-teach control.
    DragTeach {
        Off = 0, StartRecording = 1, StopRecording = 2, Replay = 3, Pause = 4,
        Continue = 5, Terminate = 6, MoveToStart = 7,
    }
}

byte_enum! {
    /// Control mode: 0x151 B0 (commanded) and 0x2A1 B0 (reported). Teaching, remote
    /// controller and linkage are only ever reported.
    CtrlMode {
        Standby = 0x00, CanCommand = 0x01, Teaching = 0x02, Ethernet = 0x03, WiFi = 0x04,
        RemoteController = 0x05, LinkageTeach = 0x06, OfflineTrajectory = 0x07,
    }
}

byte_enum! {
    /// Move mode: 0x151 B1 and 0x2A1 B2. `M` (MIT) needs firmware ≥ V1.5-2; `Cpv` needs
    /// V1.8-1 by the 0x151 documentation (V1.6.5 by another docstring; see AGILEX_CAN.md P11).
    MoveMode { P = 0x00, J = 0x01, L = 0x02, C = 0x03, M = 0x04, Cpv = 0x05 }
}

byte_enum! {
    /// 0x151 B3.
    MitMode { PositionVelocity = 0x00, Mit = 0xAD, Invalid = 0xFF }
}

byte_enum! {
    /// 0x151 B5 (firmware ≥ V1.5-2).
    InstallPosition { Unchanged = 0x00, Upright = 0x01, SideLeft = 0x02, SideRight = 0x03 }
}

byte_enum! {
    /// 0x158 B0, MOVE C point index.
    CirclePoint { Invalid = 0, Start = 1, Middle = 2, End = 3 }
}

byte_enum! {
    /// 0x159 B6.
    GripperCode { Disable = 0x00, Enable = 0x01, DisableClearError = 0x02, EnableClearError = 0x03 }
}

byte_enum! {
    /// 0x470 B0: which role the arm takes.
    Linkage { Invalid = 0x00, Leader = 0xFA, Follower = 0xFC }
}

byte_enum! {
    /// 0x470 B1..B3: identifier offset so several leader/follower pairs share a bus.
    IdOffset { None = 0x00, Plus10 = 0x10, Plus20 = 0x20 }
}

impl IdOffset {
    /// The offset added to identifiers (0, 0x10 or 0x20; unknown values add nothing).
    #[must_use]
    pub const fn add(self) -> u16 {
        match self {
            Self::Plus10 => 0x10,
            Self::Plus20 => 0x20,
            _ => 0,
        }
    }
}

byte_enum! {
    /// 0x2A1 B1.
    ArmStatus {
        Normal = 0x00, EmergencyStop = 0x01, NoSolution = 0x02, Singularity = 0x03,
        TargetOverLimit = 0x04, JointCommError = 0x05, BrakeNotReleased = 0x06,
        Collision = 0x07, DragTeachOverSpeed = 0x08, JointStatusAbnormal = 0x09,
        OtherError = 0x0A, TeachRecording = 0x0B, TeachExecuting = 0x0C, TeachPaused = 0x0D,
        MainControllerOverTemp = 0x0E, BrakeResistorOverTemp = 0x0F,
    }
}

byte_enum! {
    /// 0x2A1 B3.
    TeachStatus {
        Off = 0, RecordingStarted = 1, RecordingEnded = 2, Replaying = 3, Paused = 4,
        Resumed = 5, Terminated = 6, MovingToStart = 7,
    }
}

byte_enum! {
    /// 0x2A1 B4.
    MotionStatus { Reached = 0, NotReached = 1 }
}

byte_enum! {
    /// 0x472 B1.
    LimitQuery { AngleAndSpeed = 0x01, MaxAccel = 0x02 }
}

byte_enum! {
    /// 0x477 B0.
    ParamQuery {
        None = 0x00, EndVelAcc = 0x01, CollisionLevels = 0x02, TrajectoryIndex = 0x03,
        GripperParams = 0x04,
    }
}

byte_enum! {
    /// 0x477 B1.
    ParamSet { None = 0x00, RestoreEndVelAcc = 0x01, RestoreJointLimits = 0x02 }
}

byte_enum! {
    /// 0x477 B4 payload, valid when B3 = 0xAE.
    Load { Empty = 0, Half = 1, Full = 2, Invalid = 3 }
}
