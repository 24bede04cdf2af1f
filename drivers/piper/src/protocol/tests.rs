//! Golden bytes for every Piper frame. Expected bytes are worked out by hand from
//! AGILEX_CAN.md (section A), never produced by this code.

#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use momastage_can::{CanId, Frame};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

use super::*;

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Encodes to exactly `bytes` on `id`, and the golden frame decodes to a value that encodes
/// back to the same frame (so decoding is right whenever encoding is).
fn golden_cmd(cmd: Command, id: u16, bytes: [u8; 8]) -> Command {
    let c = Codec::default();
    let f = c.encode_command(&cmd).unwrap();
    assert_eq!(f, Frame::standard8(id, bytes), "{cmd:?}");
    let back = c.decode_command(&f).unwrap();
    assert_eq!(c.encode_command(&back).unwrap(), f, "{back:?}");
    back
}

fn golden_fb(fb: Feedback, id: u16, bytes: [u8; 8]) -> Feedback {
    golden_fb_with(Codec::default(), fb, id, bytes)
}

fn golden_fb_with(c: Codec, fb: Feedback, id: u16, bytes: [u8; 8]) -> Feedback {
    let f = c.encode_feedback(&fb).unwrap();
    assert_eq!(f, Frame::standard8(id, bytes), "{fb:?}");
    let back = c.decode_feedback(&f).unwrap();
    assert_eq!(c.encode_feedback(&back).unwrap(), f, "{back:?}");
    back
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-9, "{a} != {b}");
}

/// The bytes a command frame the decoder accepts must re-encode to (AGILEX_CAN.md A.0,
/// A.1): its own bytes, except that the reserved bytes after the last field of the layout
/// are 0x00, and that the fields the protocol ignores are written as the encoder writes them.
fn reencoded_bytes(cmd: &Command, f: &Frame) -> [u8; 8] {
    let mut d = *f.data8();
    let used = match cmd {
        Command::MotionCtrl1(_)
        | Command::EndPoseXY { .. }
        | Command::EndPoseZRx { .. }
        | Command::EndPoseRyRz { .. }
        | Command::JointCtrl { .. }
        | Command::GripperCtrl(_)
        | Command::JointMit(_)
        | Command::SetEndVelAcc(_) => 8,
        Command::SetMotorLimits(_) => 7,
        Command::ModeCtrl(_) | Command::JointConfig(_) | Command::CrashProtection(_) => 6,
        Command::ParamQuery(_) => 5,
        Command::MasterSlaveConfig(_) => 4,
        Command::MasterArmHome(_) | Command::GripperTeachParams(_) => 3,
        Command::MotorEnable { .. }
        | Command::QueryMotorLimits { .. }
        | Command::LegacyResponse { .. } => 2,
        Command::CircleUpdate(_) | Command::FirmwareQuery => 1,
    };
    d[used..].fill(0);
    match cmd {
        // 0x475 B3-4 count only with B2 = 0xAE, and 0x7FFF there means "unchanged" as well;
        // the encoder writes "unchanged" as B2 = 0x00, B3-4 = 0x7FFF.
        Command::JointConfig(_) if d[2] != 0xAE || d[3..5] == [0x7F, 0xFF] => {
            d[2..5].copy_from_slice(&[0x00, 0x7F, 0xFF]);
        }
        // 0x477 B4 counts only with B3 = 0xAE; the encoder writes the SDK's default 0x03.
        Command::ParamQuery(_) if d[3] != 0xAE => d[4] = 0x03,
        _ => {}
    }
    d
}

/// A frame `decode_command` accepts encodes again without error, to the same identifier and
/// the bytes [`reencoded_bytes`] gives, and that frame decodes to the same command. So every
/// value the encoder refuses is refused by the decoder too.
fn check_command_frame(c: &Codec, f: &Frame) -> Result<(), TestCaseError> {
    let Ok(cmd) = c.decode_command(f) else {
        return Ok(());
    };
    let encoded = c.encode_command(&cmd);
    prop_assert!(
        encoded.is_ok(),
        "{:?} decodes to {:?}, which does not encode: {:?}",
        f,
        cmd,
        encoded
    );
    let e = encoded.unwrap();
    prop_assert_eq!(e.standard_id(), f.standard_id(), "{:?}", cmd);
    prop_assert_eq!(
        e.data8(),
        &reencoded_bytes(&cmd, f),
        "{:?} from {:?}",
        cmd,
        f
    );
    prop_assert_eq!(c.decode_command(&e), Ok(cmd));
    Ok(())
}

// ---- commands ------------------------------------------------------------------------

#[test]
fn x150_motion_ctrl_1() {
    golden_cmd(
        Command::MotionCtrl1(MotionCtrl1::estop(EmergencyStop::Stop)),
        0x150,
        [0x01, 0, 0, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MotionCtrl1(MotionCtrl1::estop(EmergencyStop::Resume)),
        0x150,
        [0x02, 0, 0, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MotionCtrl1(MotionCtrl1 {
            emergency_stop: EmergencyStop::None,
            track_ctrl: TrackCtrl::Transfer,
            drag_teach: DragTeach::Replay,
            trajectory_index: 5,
            name_index: 0x1234,
            crc16: 0xABCD,
        }),
        0x150,
        [0x00, 0x07, 0x03, 0x05, 0x12, 0x34, 0xAB, 0xCD],
    );
}

#[test]
fn x151_mode_ctrl() {
    golden_cmd(
        Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, 50)),
        0x151,
        [0x01, 0x01, 0x32, 0x00, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::ModeCtrl(ModeCtrl {
            ctrl_mode: CtrlMode::CanCommand,
            move_mode: MoveMode::M,
            speed_percent: 100,
            mit_mode: MitMode::Mit,
            residence_time: 0,
            installation: InstallPosition::Upright,
        }),
        0x151,
        [0x01, 0x04, 0x64, 0xAD, 0x00, 0x01, 0, 0],
    );
}

#[test]
fn x152_to_x154_end_pose() {
    let back = golden_cmd(
        Command::EndPoseXY {
            x: 0.123_456,
            y: -0.05,
        },
        0x152,
        [0x00, 0x01, 0xE2, 0x40, 0xFF, 0xFF, 0x3C, 0xB0],
    );
    let Command::EndPoseXY { x, y } = back else {
        panic!("{back:?}")
    };
    close(x, 0.123_456);
    close(y, -0.05);
    golden_cmd(
        Command::EndPoseZRx {
            z: 0.3,
            rx: deg(180.0),
        },
        0x153,
        [0x00, 0x04, 0x93, 0xE0, 0x00, 0x02, 0xBF, 0x20],
    );
    golden_cmd(
        Command::EndPoseRyRz {
            ry: deg(-90.0),
            rz: deg(45.5),
        },
        0x154,
        [0xFF, 0xFE, 0xA0, 0x70, 0x00, 0x00, 0xB1, 0xBC],
    );
}

#[test]
fn x155_to_x157_joint_ctrl() {
    let back = golden_cmd(
        Command::JointCtrl {
            pair: JointPair::J12,
            first: deg(90.0),
            second: deg(-1.5),
        },
        0x155,
        [0x00, 0x01, 0x5F, 0x90, 0xFF, 0xFF, 0xFA, 0x24],
    );
    let Command::JointCtrl { first, second, .. } = back else {
        panic!("{back:?}")
    };
    close(first, deg(90.0));
    close(second, deg(-1.5));
    golden_cmd(
        Command::JointCtrl {
            pair: JointPair::J34,
            first: deg(-170.0),
            second: deg(100.0),
        },
        0x156,
        [0xFF, 0xFD, 0x67, 0xF0, 0x00, 0x01, 0x86, 0xA0],
    );
    golden_cmd(
        Command::JointCtrl {
            pair: JointPair::J56,
            first: 0.0,
            second: deg(120.0),
        },
        0x157,
        [0, 0, 0, 0, 0x00, 0x01, 0xD4, 0xC0],
    );
}

#[test]
fn x158_circle_update() {
    golden_cmd(
        Command::CircleUpdate(CirclePoint::Middle),
        0x158,
        [0x02, 0, 0, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x159_gripper_ctrl() {
    let back = golden_cmd(
        Command::GripperCtrl(GripperCtrl {
            stroke: 0.05,
            effort: 1.0,
            code: GripperCode::Enable,
            set_zero: false,
        }),
        0x159,
        [0x00, 0x00, 0xC3, 0x50, 0x03, 0xE8, 0x01, 0x00],
    );
    let Command::GripperCtrl(g) = back else {
        panic!("{back:?}")
    };
    close(g.stroke, 0.05);
    close(g.effort, 1.0);
    golden_cmd(
        Command::GripperCtrl(GripperCtrl {
            stroke: 0.0,
            effort: 0.0,
            code: GripperCode::Disable,
            set_zero: true,
        }),
        0x159,
        [0, 0, 0, 0, 0, 0, 0x00, 0xAE],
    );
}

#[test]
fn x159_gripper_effort_edge() {
    // 70 mm = 70 000 µm = 0x00011170; 5 N·m = 5000 × 0.001 N·m = 0x1388, the top of the
    // documented 0..5000.
    let at_max = GripperCtrl {
        stroke: 0.07,
        effort: 5.0,
        code: GripperCode::Enable,
        set_zero: false,
    };
    let back = golden_cmd(
        Command::GripperCtrl(at_max),
        0x159,
        [0x00, 0x01, 0x11, 0x70, 0x13, 0x88, 0x01, 0x00],
    );
    assert_eq!(back, Command::GripperCtrl(at_max));
    let c = Codec::default();
    // One step above the range (0x1389 = 5.001 N·m), 0x1400 = 5.12 N·m and the largest u16
    // (65.535 N·m) are refused by the encoder and, in a frame, by the decoder, as a command
    // and as a leader arm's frame, all with the same error.
    for (hi, lo, effort) in [
        (0x13, 0x89, 5.001),
        (0x14, 0x00, 5.12),
        (0xFF, 0xFF, 65.535),
    ] {
        let err = ProtocolError::OutOfRange {
            field: "gripper.effort",
            value: effort,
        };
        let f = Frame::standard8(0x159, [0x00, 0x01, 0x11, 0x70, hi, lo, 0x01, 0x00]);
        assert_eq!(c.decode_command(&f), Err(err.clone()), "{f:?}");
        assert_eq!(c.decode_feedback(&f).err(), Some(err.clone()), "{f:?}");
        let cmd = Command::GripperCtrl(GripperCtrl { effort, ..at_max });
        assert_eq!(c.encode_command(&cmd).err(), Some(err), "{cmd:?}");
    }
    assert_eq!(
        c.decode_command(&Frame::standard8(
            0x159,
            [0, 0, 0, 0, 0x13, 0x89, 0x01, 0x00]
        ))
        .unwrap_err()
        .to_string(),
        "gripper.effort = 5.001 is outside the range of its field"
    );
    // Negative efforts cannot be sent (the field is unsigned).
    let cmd = Command::GripperCtrl(GripperCtrl {
        effort: -0.001,
        ..at_max
    });
    assert!(matches!(
        c.encode_command(&cmd),
        Err(ProtocolError::OutOfRange {
            field: "gripper.effort",
            ..
        })
    ));
}

#[test]
fn x15a_to_x15f_joint_mit() {
    // pos (0+12.5)·65535/25 = 32767.5 → 0x7FFF; vel 2047.5 → 0x7FF; kp 10·4095/500 = 81.9
    // → 0x051; kd 5.8·409.5 = 2375.1 → 0x947; t 8·255/16 = 127.5 → 0x7F.
    // check = 7F^FF^7F^F0^51^94^77 = 0xBD → 0xD.
    golden_cmd(
        Command::JointMit(JointMit {
            joint: 1,
            position: 0.0,
            velocity: 0.0,
            kp: 10.0,
            kd: 0.8,
            torque: 0.0,
        }),
        0x15A,
        [0x7F, 0xFF, 0x7F, 0xF0, 0x51, 0x94, 0x77, 0xFD],
    );
    // pos 13.5·2621.4 = 35388.9 → 0x8A3C; vel 43·45.5 = 1956.5 → 0x7A4; kp 50·8.19 = 409.5
    // → 0x199; kd 6·409.5 = 2457 → 0x999; t 6·15.9375 = 95.6 → 0x5F; check 0x8.
    golden_cmd(
        Command::JointMit(JointMit {
            joint: 6,
            position: 1.0,
            velocity: -2.0,
            kp: 50.0,
            kd: 1.0,
            torque: -2.0,
        }),
        0x15F,
        [0x8A, 0x3C, 0x7A, 0x41, 0x99, 0x99, 0x95, 0xF8],
    );
}

#[test]
fn x191_master_arm_home() {
    golden_cmd(
        Command::MasterArmHome(HomeMode::RestoreMasterSlave),
        0x191,
        [0x01, 0x00, 0x00, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MasterArmHome(HomeMode::MasterToZero),
        0x191,
        [0x01, 0x01, 0x01, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MasterArmHome(HomeMode::MasterAndSlaveToZero),
        0x191,
        [0x01, 0x00, 0x01, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x470_master_slave_config() {
    golden_cmd(
        Command::MasterSlaveConfig(MasterSlaveConfig {
            linkage: Linkage::Leader,
            feedback_offset: IdOffset::Plus10,
            control_offset: IdOffset::None,
            target_offset: IdOffset::None,
        }),
        0x470,
        [0xFA, 0x10, 0x00, 0x00, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MasterSlaveConfig(MasterSlaveConfig {
            linkage: Linkage::Follower,
            feedback_offset: IdOffset::None,
            control_offset: IdOffset::Plus20,
            target_offset: IdOffset::Plus10,
        }),
        0x470,
        [0xFC, 0x00, 0x20, 0x10, 0, 0, 0, 0],
    );
}

#[test]
fn x471_motor_enable() {
    golden_cmd(
        Command::MotorEnable {
            motor: MotorSelect::All,
            enable: true,
        },
        0x471,
        [0x07, 0x02, 0, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MotorEnable {
            motor: MotorSelect::Joint(3),
            enable: false,
        },
        0x471,
        [0x03, 0x01, 0, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::MotorEnable {
            motor: MotorSelect::AllWithGripper,
            enable: true,
        },
        0x471,
        [0xFF, 0x02, 0, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x472_query_motor_limits() {
    golden_cmd(
        Command::QueryMotorLimits {
            motor: 2,
            query: LimitQuery::MaxAccel,
        },
        0x472,
        [0x02, 0x02, 0, 0, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::QueryMotorLimits {
            motor: 6,
            query: LimitQuery::AngleAndSpeed,
        },
        0x472,
        [0x06, 0x01, 0, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x474_set_motor_limits() {
    // 150° = 1500 × 0.1° = 0x05DC; −150° = 0xFA24; 3 rad/s = 3000 = 0x0BB8.
    golden_cmd(
        Command::SetMotorLimits(SetMotorLimits {
            motor: 1,
            max_angle: Some(deg(150.0)),
            min_angle: Some(deg(-150.0)),
            max_speed: Some(3.0),
        }),
        0x474,
        [0x01, 0x05, 0xDC, 0xFA, 0x24, 0x0B, 0xB8, 0x00],
    );
    golden_cmd(
        Command::SetMotorLimits(SetMotorLimits {
            motor: 4,
            max_angle: None,
            min_angle: None,
            max_speed: None,
        }),
        0x474,
        [0x04, 0x7F, 0xFF, 0x7F, 0xFF, 0x7F, 0xFF, 0x00],
    );
}

#[test]
fn x475_joint_config() {
    // 5 rad/s² in 0.01 steps = 500 = 0x01F4.
    golden_cmd(
        Command::JointConfig(JointConfig {
            motor: MotorSelect::All,
            set_zero: false,
            max_accel: Some(5.0),
            clear_error: true,
        }),
        0x475,
        [0x07, 0x00, 0xAE, 0x01, 0xF4, 0xAE, 0, 0],
    );
    golden_cmd(
        Command::JointConfig(JointConfig {
            motor: MotorSelect::Joint(2),
            set_zero: true,
            max_accel: None,
            clear_error: false,
        }),
        0x475,
        [0x02, 0xAE, 0x00, 0x7F, 0xFF, 0x00, 0, 0],
    );
    // With the CHANGELOG's unit (0.001 rad/s²), 5 rad/s² is 5000 = 0x1388.
    let c = Codec::new(ProtocolOptions {
        joint_accel_set_unit: AccelUnit::MilliRadPerS2,
        ..ProtocolOptions::default()
    });
    let f = c
        .encode_command(&Command::JointConfig(JointConfig {
            motor: MotorSelect::Joint(1),
            set_zero: false,
            max_accel: Some(5.0),
            clear_error: false,
        }))
        .unwrap();
    assert_eq!(f.data(), &[0x01, 0x00, 0xAE, 0x13, 0x88, 0x00, 0, 0]);
}

#[test]
fn x476_legacy_response() {
    golden_cmd(
        Command::LegacyResponse { index: 3, flag: 1 },
        0x476,
        [0x03, 0x01, 0, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x477_param_query() {
    golden_cmd(
        Command::ParamQuery(ParamQueryCmd::query(ParamQuery::CollisionLevels)),
        0x477,
        [0x02, 0x00, 0x00, 0x00, 0x03, 0, 0, 0],
    );
    let switch_on = Command::ParamQuery(ParamQueryCmd {
        query: ParamQuery::None,
        set: ParamSet::RestoreJointLimits,
        periodic_end_vel_acc: Some(true),
        load: Some(Load::Full),
    });
    golden_cmd(switch_on, 0x477, [0x00, 0x02, 0x02, 0xAE, 0x02, 0, 0, 0]);
    // The other reading of P3: 0x01 enables.
    let c = Codec::new(ProtocolOptions {
        feedback_switch: FeedbackSwitchEncoding::EnableIs01,
        ..ProtocolOptions::default()
    });
    assert_eq!(c.encode_command(&switch_on).unwrap().data()[2], 0x01);
}

#[test]
fn x479_set_end_vel_acc() {
    golden_cmd(
        Command::SetEndVelAcc(SetEndVelAcc {
            max_linear_vel: Some(1.0),
            max_angular_vel: Some(2.5),
            max_linear_acc: Some(0.5),
            max_angular_acc: None,
        }),
        0x479,
        [0x03, 0xE8, 0x09, 0xC4, 0x01, 0xF4, 0x7F, 0xFF],
    );
}

#[test]
fn x47a_crash_protection() {
    golden_cmd(
        Command::CrashProtection([1, 2, 3, 4, 5, 6]),
        0x47A,
        [1, 2, 3, 4, 5, 6, 0, 0],
    );
    golden_cmd(
        Command::CrashProtection([COLLISION_LEVEL_UNCHANGED; 6]),
        0x47A,
        [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0, 0],
    );
}

#[test]
fn x47d_gripper_teach_params() {
    golden_cmd(
        Command::GripperTeachParams(GripperTeachParams {
            stroke_coefficient_percent: 150,
            max_stroke: 0.07,
            friction: 5,
        }),
        0x47D,
        [0x96, 0x46, 0x05, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x4af_firmware_query() {
    golden_cmd(Command::FirmwareQuery, 0x4AF, [0x01, 0, 0, 0, 0, 0, 0, 0]);
    let c = Codec::default();
    // A firmware reply chunk on the same identifier is not a request.
    assert_eq!(
        c.decode_command(&Frame::standard8(0x4AF, *b"S-V1.6-5")),
        Err(ProtocolError::InvalidValue {
            field: "firmware_query",
            raw: 0x53
        })
    );
    assert_eq!(
        c.decode_command(&Frame::standard_short(0x4AF, [0; 8], 0)),
        Err(ProtocolError::ShortFrame {
            id: 0x4AF,
            len: 0,
            need: 1
        })
    );
}

#[test]
fn control_offset_moves_0x15x() {
    let c = Codec::new(ProtocolOptions {
        control_id_offset: IdOffset::Plus10,
        ..ProtocolOptions::default()
    });
    let cmd = Command::JointCtrl {
        pair: JointPair::J12,
        first: 0.0,
        second: 0.0,
    };
    let f = c.encode_command(&cmd).unwrap();
    assert_eq!(f.standard_id(), Some(0x165));
    assert_eq!(c.decode_command(&f).unwrap(), cmd);
}

#[test]
fn range_refusals_agree() {
    // A value the encoder refuses is refused by the decoder with the same error.
    let c = Codec::default();
    let cases = [
        (
            Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, 101)),
            Frame::standard8(0x151, [0x01, 0x01, 101, 0x00, 0, 0, 0, 0]),
            ProtocolError::OutOfRange {
                field: "speed_percent",
                value: 101.0,
            },
        ),
        (
            Command::CrashProtection([1, 1, 9, 1, 1, 1]),
            Frame::standard8(0x47A, [1, 1, 9, 1, 1, 1, 0, 0]),
            ProtocolError::OutOfRange {
                field: "collision_level",
                value: 9.0,
            },
        ),
        (
            Command::GripperCtrl(GripperCtrl {
                stroke: 0.0,
                effort: 5.12,
                code: GripperCode::Enable,
                set_zero: false,
            }),
            Frame::standard8(0x159, [0, 0, 0, 0, 0x14, 0x00, 0x01, 0x00]),
            ProtocolError::OutOfRange {
                field: "gripper.effort",
                value: 5.12,
            },
        ),
    ];
    for (cmd, frame, err) in cases {
        assert_eq!(c.encode_command(&cmd), Err(err.clone()), "{cmd:?}");
        assert_eq!(c.decode_command(&frame), Err(err), "{frame:?}");
    }
}

#[test]
fn ignored_fields_reencode_as_the_encoder_writes_them() {
    let c = Codec::default();
    let unchanged = Command::JointConfig(JointConfig {
        motor: MotorSelect::Joint(3),
        set_zero: false,
        max_accel: None,
        clear_error: false,
    });
    // 0x475 "acceleration unchanged", spelled three ways: the SDK's B2 = 0 with B3-4 = 0,
    // B2 = 0 with anything in B3-4, and B2 = 0xAE with 0x7FFF. All re-encode as the first
    // golden frame of `x475_joint_config` does.
    for d in [
        [0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0, 0],
        [0x03, 0x00, 0x00, 0x12, 0x34, 0x00, 0, 0],
        [0x03, 0x00, 0xAE, 0x7F, 0xFF, 0x00, 0, 0],
    ] {
        let f = Frame::standard8(0x475, d);
        assert_eq!(c.decode_command(&f), Ok(unchanged), "{d:02x?}");
        check_command_frame(&c, &f).unwrap();
    }
    assert_eq!(
        c.encode_command(&unchanged).unwrap().data(),
        &[0x03, 0x00, 0x00, 0x7F, 0xFF, 0x00, 0, 0]
    );
    // 0x477 B4 without B3 = 0xAE is not a load.
    let f = Frame::standard8(0x477, [0x01, 0x00, 0x00, 0x00, 0x02, 0, 0, 0]);
    assert_eq!(
        c.decode_command(&f),
        Ok(Command::ParamQuery(ParamQueryCmd::query(
            ParamQuery::EndVelAcc
        )))
    );
    check_command_frame(&c, &f).unwrap();
    // Reserved bytes are ignored and come back as 0x00.
    let f = Frame::standard8(0x471, [0x07, 0x02, 0x55, 0x55, 0x55, 0x55, 0x55, 0x55]);
    check_command_frame(&c, &f).unwrap();
    assert_eq!(
        c.encode_command(&c.decode_command(&f).unwrap())
            .unwrap()
            .data(),
        &[0x07, 0x02, 0, 0, 0, 0, 0, 0]
    );
}

#[test]
fn every_mit_code_survives_decoding() {
    // Each code of each field decodes to a value that quantises back to the same code, also
    // for a torque limit whose top code would otherwise decode one rounding error above it.
    for limit in [8.0, 18.0, 47.955_191_745_681_99] {
        let r = MitRanges::with_torque_limit(limit);
        for (range, bits) in [
            (r.position, 16),
            (r.velocity, 12),
            (r.kp, 12),
            (r.kd, 12),
            (r.torque, 8),
        ] {
            let top = u16::try_from((1u32 << bits) - 1).unwrap();
            for q in 0..=top {
                let x = mit::dequantize(q, range, bits);
                assert_eq!(
                    mit::quantize(x, range, bits, "field"),
                    Ok(q),
                    "{range:?} {bits} bits, code {q}: {x}"
                );
            }
        }
    }
}

// ---- feedback ------------------------------------------------------------------------

#[test]
fn x2a1_arm_status() {
    let back = golden_fb(
        Feedback::ArmStatus(ArmStatusFrame {
            ctrl_mode: CtrlMode::CanCommand,
            arm_status: ArmStatus::Normal,
            mode_feed: MoveMode::J,
            teach_status: TeachStatus::Off,
            motion_status: MotionStatus::Reached,
            trajectory_point: 0,
            errors: ArmErrorBits(0x0201),
        }),
        0x2A1,
        [0x01, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x01],
    );
    let Feedback::ArmStatus(s) = back else {
        panic!("{back:?}")
    };
    // 0x0201: J2 over its limit (high byte bit 1) and J1 communication error (low bit 0).
    assert!(s.errors.joint_over_limit(2));
    assert!(s.errors.joint_comm_error(1));
    assert!(!s.errors.joint_over_limit(1));
    assert!(!s.errors.joint_comm_error(2));
    let f = Frame::standard8(0x2A1, [0x06, 0x07, 0x04, 0x03, 0x01, 0x09, 0, 0]);
    let Feedback::ArmStatus(s) = Codec::default().decode_feedback(&f).unwrap() else {
        panic!()
    };
    assert_eq!(s.ctrl_mode, CtrlMode::LinkageTeach);
    assert_eq!(s.arm_status, ArmStatus::Collision);
    assert_eq!(s.mode_feed, MoveMode::M);
    assert_eq!(s.teach_status, TeachStatus::Replaying);
    assert_eq!(s.motion_status, MotionStatus::NotReached);
    assert_eq!(s.trajectory_point, 9);
}

#[test]
fn x2a2_to_x2a4_end_pose() {
    golden_fb(
        Feedback::EndPoseXY {
            x: 0.056_127,
            y: 0.0,
        },
        0x2A2,
        [0x00, 0x00, 0xDB, 0x3F, 0, 0, 0, 0],
    );
    golden_fb(
        Feedback::EndPoseZRx {
            z: 0.213_266,
            rx: deg(-179.9),
        },
        0x2A3,
        [0x00, 0x03, 0x41, 0x12, 0xFF, 0xFD, 0x41, 0x44],
    );
    golden_fb(
        Feedback::EndPoseRyRz {
            ry: deg(85.0),
            rz: deg(-10.0),
        },
        0x2A4,
        [0x00, 0x01, 0x4C, 0x08, 0xFF, 0xFF, 0xD8, 0xF0],
    );
}

#[test]
fn x2a5_to_x2a7_joints() {
    let back = golden_fb(
        Feedback::Joints {
            pair: JointPair::J12,
            first: deg(10.0),
            second: deg(20.0),
        },
        0x2A5,
        [0x00, 0x00, 0x27, 0x10, 0x00, 0x00, 0x4E, 0x20],
    );
    let Feedback::Joints { first, second, .. } = back else {
        panic!("{back:?}")
    };
    close(first, deg(10.0));
    close(second, deg(20.0));
    golden_fb(
        Feedback::Joints {
            pair: JointPair::J34,
            first: deg(-170.0),
            second: deg(100.0),
        },
        0x2A6,
        [0xFF, 0xFD, 0x67, 0xF0, 0x00, 0x01, 0x86, 0xA0],
    );
    golden_fb(
        Feedback::Joints {
            pair: JointPair::J56,
            first: deg(-90.0),
            second: deg(90.0),
        },
        0x2A7,
        [0xFF, 0xFE, 0xA0, 0x70, 0x00, 0x01, 0x5F, 0x90],
    );
}

#[test]
fn x2a8_gripper() {
    let back = golden_fb(
        Feedback::Gripper(GripperFeedback {
            stroke: 0.0704,
            effort: -0.5,
            status: GripperStatusBits(0xC0),
        }),
        0x2A8,
        [0x00, 0x01, 0x13, 0x00, 0xFE, 0x0C, 0xC0, 0x00],
    );
    let Feedback::Gripper(g) = back else {
        panic!("{back:?}")
    };
    assert!(g.status.enabled() && g.status.homed() && !g.status.driver_error());
    close(g.effort, -0.5);
}

#[test]
fn x251_to_x256_motor_high_speed() {
    // 1.5 rad/s = 0x05DC; −2 A = 0xF830; position 90° at 0.001°/count = 0x00015F90.
    let back = golden_fb(
        Feedback::MotorHighSpeed(MotorHighSpeed {
            joint: 1,
            speed: 1.5,
            current: -2.0,
            position: deg(90.0),
        }),
        0x251,
        [0x05, 0xDC, 0xF8, 0x30, 0x00, 0x01, 0x5F, 0x90],
    );
    let Feedback::MotorHighSpeed(m) = back else {
        panic!("{back:?}")
    };
    close(m.position, deg(90.0));
    golden_fb(
        Feedback::MotorHighSpeed(MotorHighSpeed {
            joint: 6,
            speed: 0.0,
            current: 0.0,
            position: 0.0,
        }),
        0x256,
        [0; 8],
    );
}

#[test]
fn x261_to_x266_motor_low_speed() {
    // 24.5 V = 245 = 0x00F5; 35 °C = 0x0023; −5 °C = 0xFB; enabled = bit 6; 1.234 A = 0x04D2.
    let back = golden_fb(
        Feedback::MotorLowSpeed(MotorLowSpeed {
            joint: 6,
            voltage: 24.5,
            driver_temperature: 35.0,
            motor_temperature: -5.0,
            status: DriverStatusBits(0x40),
            bus_current: 1.234,
        }),
        0x266,
        [0x00, 0xF5, 0x00, 0x23, 0xFB, 0x40, 0x04, 0xD2],
    );
    let Feedback::MotorLowSpeed(m) = back else {
        panic!("{back:?}")
    };
    assert!(m.status.enabled() && !m.status.collision_protection());
    close(m.motor_temperature, -5.0);
    golden_fb(
        Feedback::MotorLowSpeed(MotorLowSpeed {
            joint: 1,
            voltage: 0.0,
            driver_temperature: -1.0,
            motor_temperature: 0.0,
            status: DriverStatusBits(0x10),
            bus_current: 0.0,
        }),
        0x261,
        [0x00, 0x00, 0xFF, 0xFF, 0x00, 0x10, 0x00, 0x00],
    );
}

#[test]
fn x473_motor_limits() {
    golden_fb(
        Feedback::MotorLimits(MotorLimits {
            motor: 1,
            max_angle: deg(150.0),
            min_angle: deg(-150.0),
            max_speed: 3.0,
        }),
        0x473,
        [0x01, 0x05, 0xDC, 0xFA, 0x24, 0x0B, 0xB8, 0x00],
    );
}

#[test]
fn x476_set_response() {
    golden_fb(
        Feedback::SetResponse(SetResponse {
            command_id: 0x475,
            zero_set_ok: true,
            point_index: 0,
        }),
        0x476,
        [0x75, 0x01, 0x00, 0, 0, 0, 0, 0],
    );
    golden_fb(
        Feedback::SetResponse(SetResponse {
            command_id: 0x450,
            zero_set_ok: false,
            point_index: 12,
        }),
        0x476,
        [0x50, 0x00, 0x0C, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x478_end_vel_acc() {
    golden_fb(
        Feedback::EndVelAcc(EndVelAccLimits {
            max_linear_vel: 1.0,
            max_angular_vel: 2.5,
            max_linear_acc: 0.5,
            max_angular_acc: 3.0,
        }),
        0x478,
        [0x03, 0xE8, 0x09, 0xC4, 0x01, 0xF4, 0x0B, 0xB8],
    );
}

#[test]
fn x47b_collision_levels() {
    golden_fb(
        Feedback::CollisionLevels([8, 7, 6, 5, 4, 3]),
        0x47B,
        [8, 7, 6, 5, 4, 3, 0, 0],
    );
}

#[test]
fn x47c_max_accel() {
    // 0.5 rad/s² at the documented 0.001 rad/s² = 500 = 0x01F4.
    golden_fb(
        Feedback::MotorMaxAccel {
            motor: 3,
            max_accel: 0.5,
        },
        0x47C,
        [0x03, 0x01, 0xF4, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x47e_gripper_teach_params() {
    golden_fb(
        Feedback::GripperTeachParams(GripperTeachParams {
            stroke_coefficient_percent: 100,
            max_stroke: 0.1,
            friction: 1,
        }),
        0x47E,
        [0x64, 0x64, 0x01, 0, 0, 0, 0, 0],
    );
}

#[test]
fn x481_to_x486_joint_end_vel_acc() {
    let l = EndVelAccLimits {
        max_linear_vel: 1.0,
        max_angular_vel: 1.0,
        max_linear_acc: 1.0,
        max_angular_acc: 1.0,
    };
    golden_fb(
        Feedback::JointEndVelAcc {
            joint: 1,
            limits: l,
        },
        0x481,
        [0x03, 0xE8, 0x03, 0xE8, 0x03, 0xE8, 0x03, 0xE8],
    );
    golden_fb(
        Feedback::JointEndVelAcc {
            joint: 6,
            limits: l,
        },
        0x486,
        [0x03, 0xE8, 0x03, 0xE8, 0x03, 0xE8, 0x03, 0xE8],
    );
}

#[test]
fn x4af_firmware_chunks() {
    golden_fb(
        Feedback::FirmwareChunk(*b"S-V1.6-5"),
        0x4AF,
        [0x53, 0x2D, 0x56, 0x31, 0x2E, 0x36, 0x2D, 0x35],
    );
    let mut a = FirmwareAssembler::new();
    assert_eq!(a.push(b"xxxxxS-V"), None);
    assert_eq!(a.push(b"1.8-1\0\0\0").as_deref(), Some("S-V1.8-1"));
}

#[test]
fn leader_frames_decode_as_leader_commands() {
    let c = Codec::default();
    let f = Frame::standard8(0x155, [0x00, 0x01, 0x5F, 0x90, 0xFF, 0xFF, 0xFA, 0x24]);
    let Feedback::Leader(Command::JointCtrl { pair, first, .. }) = c.decode_feedback(&f).unwrap()
    else {
        panic!()
    };
    assert_eq!(pair, JointPair::J12);
    close(first, deg(90.0));
    let g = Frame::standard8(0x159, [0x00, 0x00, 0xC3, 0x50, 0x03, 0xE8, 0x01, 0x00]);
    assert!(matches!(
        c.decode_feedback(&g).unwrap(),
        Feedback::Leader(Command::GripperCtrl(_))
    ));
}

#[test]
fn feedback_offset_moves_0x2ax() {
    let c = Codec::new(ProtocolOptions {
        feedback_id_offset: IdOffset::Plus10,
        ..ProtocolOptions::default()
    });
    golden_fb_with(
        c,
        Feedback::Joints {
            pair: JointPair::J12,
            first: deg(10.0),
            second: deg(20.0),
        },
        0x2B5,
        [0x00, 0x00, 0x27, 0x10, 0x00, 0x00, 0x4E, 0x20],
    );
    // With the offset, the unshifted identifier is not feedback any more.
    assert!(c.decode_feedback(&Frame::standard8(0x2A5, [0; 8])).is_err());
}

// ---- errors --------------------------------------------------------------------------

#[test]
fn x121_light_control_has_no_layout_and_is_refused() {
    // AGILEX_CAN.md A.1 lists 0x121 in the identifier table only, with no encoder or layout
    // (tag `?`): the codec refuses it in both directions rather than guess one.
    let c = Codec::default();
    for len in [0u8, 1, 8] {
        let f = Frame::standard_short(0x121, [1; 8], len);
        assert_eq!(c.decode_command(&f), Err(ProtocolError::UnknownId(0x121)));
        assert_eq!(c.decode_feedback(&f), Err(ProtocolError::UnknownId(0x121)));
    }
}

#[test]
fn malformed_frames_give_typed_errors() {
    let c = Codec::default();
    assert_eq!(
        c.decode_feedback(&Frame::standard8(0x123, [0; 8])),
        Err(ProtocolError::UnknownId(0x123))
    );
    assert_eq!(
        c.decode_feedback(&Frame::standard_short(0x2A5, [0; 8], 4)),
        Err(ProtocolError::ShortFrame {
            id: 0x2A5,
            len: 4,
            need: 8
        })
    );
    let ext = Frame::new(CanId::extended(0x2A5).unwrap(), &[0; 8]).unwrap();
    assert!(matches!(
        c.decode_feedback(&ext),
        Err(ProtocolError::UnknownId(_))
    ));
    let mut bad_mit = [0x7F, 0xFF, 0x7F, 0xF0, 0x51, 0x94, 0x77, 0xFD];
    bad_mit[7] ^= 0x01;
    assert!(matches!(
        c.decode_command(&Frame::standard8(0x15A, bad_mit)),
        Err(ProtocolError::Checksum { .. })
    ));
    assert!(matches!(
        c.decode_command(&Frame::standard8(0x471, [0x07, 0x05, 0, 0, 0, 0, 0, 0])),
        Err(ProtocolError::InvalidValue { .. })
    ));
    assert!(matches!(
        c.decode_feedback(&Frame::standard8(0x473, [0x09, 0, 0, 0, 0, 0, 0, 0])),
        Err(ProtocolError::InvalidValue { .. })
    ));
}

#[test]
fn unrepresentable_values_are_refused() {
    let c = Codec::default();
    let bad = [
        Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, 101)),
        Command::JointCtrl {
            pair: JointPair::J12,
            first: f64::NAN,
            second: 0.0,
        },
        Command::JointCtrl {
            pair: JointPair::J12,
            first: 1e9,
            second: 0.0,
        },
        Command::GripperCtrl(GripperCtrl {
            stroke: 0.05,
            effort: 6.0,
            code: GripperCode::Enable,
            set_zero: false,
        }),
        Command::QueryMotorLimits {
            motor: 0,
            query: LimitQuery::MaxAccel,
        },
        Command::JointMit(JointMit {
            joint: 1,
            position: 13.0,
            velocity: 0.0,
            kp: 0.0,
            kd: 0.0,
            torque: 0.0,
        }),
        Command::CrashProtection([9, 0, 0, 0, 0, 0]),
    ];
    for cmd in bad {
        assert!(
            matches!(
                c.encode_command(&cmd),
                Err(ProtocolError::OutOfRange { .. })
            ),
            "{cmd:?}"
        );
    }
}

/// Command identifiers before the control-id offset.
fn command_ids() -> Vec<u16> {
    (0x150..=0x15F)
        .chain([
            0x191, 0x470, 0x471, 0x472, 0x474, 0x475, 0x476, 0x477, 0x479, 0x47A, 0x47D, 0x4AF,
        ])
        .collect()
}

/// A payload byte: most often one that the layouts give a meaning (flags, the 0xAE marker,
/// halves of 0x7FFF, the 5000 effort limit), otherwise any byte.
fn wire_byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        1 => any::<u8>(),
        3 => prop::sample::select(vec![
            0x00u8, 0x01, 0x02, 0x03, 0x07, 0x13, 0x88, 0x89, 0x7F, 0xAE, 0xFF,
        ]),
    ]
}

/// A codec under options that change how command frames are laid out or read.
fn any_codec() -> impl Strategy<Value = Codec> {
    (
        prop::sample::select(vec![IdOffset::None, IdOffset::Plus10, IdOffset::Plus20]),
        prop_oneof![Just(8.0), Just(18.0), 0.5f64..50.0],
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(
            |(control_id_offset, mit_torque_limit_nm, milli, enable_01)| {
                Codec::new(ProtocolOptions {
                    control_id_offset,
                    mit_torque_limit_nm,
                    joint_accel_set_unit: if milli {
                        AccelUnit::MilliRadPerS2
                    } else {
                        AccelUnit::CentiRadPerS2
                    },
                    feedback_switch: if enable_01 {
                        FeedbackSwitchEncoding::EnableIs01
                    } else {
                        FeedbackSwitchEncoding::EnableIs02
                    },
                    ..ProtocolOptions::default()
                })
            },
        )
}

proptest! {
    /// Any frame on any identifier: decoding never panics; a decoded feedback frame encodes
    /// again and decodes to the same value; a decoded command frame re-encodes to the same
    /// bytes (see `check_command_frame`).
    #[test]
    fn decoders_never_panic_and_are_stable(
        id in 0x100u16..0x500,
        len in 0u8..=8,
        bytes in any::<[u8; 8]>(),
    ) {
        let c = Codec::default();
        let f = Frame::standard_short(id, bytes, len);
        if let Ok(fb) = c.decode_feedback(&f) {
            let again = c.decode_feedback(&c.encode_feedback(&fb).unwrap()).unwrap();
            prop_assert_eq!(again, fb);
        }
        check_command_frame(&c, &f)?;
    }

    /// Frames on the command identifiers only, with bytes biased towards the values the
    /// layouts single out, under varied options.
    #[test]
    fn command_frames_reencode_to_the_same_bytes(
        c in any_codec(),
        base in prop::sample::select(command_ids()),
        len in prop_oneof![3 => Just(8u8), 1 => 0u8..8],
        mut bytes in prop::array::uniform8(wire_byte()),
        fix_mit_check in any::<bool>(),
    ) {
        let is_control = (0x150..=0x15F).contains(&base);
        let id = if is_control { base + c.options().control_id_offset.add() } else { base };
        if base >= 0x15A && is_control && fix_mit_check {
            bytes[7] = (bytes[7] & 0xF0) | mit::check_nibble(&bytes);
        }
        check_command_frame(&c, &Frame::standard_short(id, bytes, len))?;
    }

    #[test]
    fn joint_commands_roundtrip_within_a_step(a in -3.0f64..3.0, b in -3.0f64..3.0) {
        let c = Codec::default();
        let cmd = Command::JointCtrl { pair: JointPair::J34, first: a, second: b };
        let back = c.decode_command(&c.encode_command(&cmd).unwrap()).unwrap();
        let Command::JointCtrl { first, second, .. } = back else { panic!() };
        let step = 0.001f64.to_radians();
        prop_assert!((first - a).abs() <= step / 2.0 + 1e-12);
        prop_assert!((second - b).abs() <= step / 2.0 + 1e-12);
    }

    #[test]
    fn mit_roundtrips_within_a_step(
        p in -12.5f64..12.5, v in -45.0f64..45.0, kp in 0.0f64..500.0,
        kd in -5.0f64..5.0, t in -8.0f64..8.0, joint in 1u8..=6,
    ) {
        let c = Codec::default();
        let m = JointMit { joint, position: p, velocity: v, kp, kd, torque: t };
        let back = c.decode_command(&c.encode_command(&Command::JointMit(m)).unwrap()).unwrap();
        let Command::JointMit(b) = back else { panic!() };
        prop_assert_eq!(b.joint, joint);
        prop_assert!((b.position - p).abs() <= 25.0 / 65535.0 + 1e-9);
        prop_assert!((b.velocity - v).abs() <= 90.0 / 4095.0 + 1e-9);
        prop_assert!((b.torque - t).abs() <= 16.0 / 255.0 + 1e-9);
    }
}
