//! Golden bytes for every Tracer frame, worked out by hand from AGILEX_CAN.md section B.

#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use momastage_can::Frame;
use proptest::prelude::*;

use super::*;

fn golden_cmd_with(c: Codec, cmd: Command, expected: Frame) {
    let f = c.encode_command(&cmd).unwrap();
    assert_eq!(f, expected, "{cmd:?}");
    let back = c.decode_command(&f).unwrap();
    assert_eq!(c.encode_command(&back).unwrap(), f, "{back:?}");
}

fn golden_cmd(cmd: Command, id: u16, bytes: [u8; 8]) {
    golden_cmd_with(Codec::default(), cmd, Frame::standard8(id, bytes));
}

fn golden_fb(fb: Feedback, id: u16, bytes: [u8; 8]) -> Feedback {
    let c = Codec::default();
    let f = c.encode_feedback(&fb).unwrap();
    assert_eq!(f, Frame::standard8(id, bytes), "{fb:?}");
    let back = c.decode_feedback(&f).unwrap();
    assert_eq!(c.encode_feedback(&back).unwrap(), f, "{back:?}");
    back
}

#[test]
fn x111_motion() {
    // 0.5 m/s = 500 mm/s = 0x01F4; −0.3 rad/s = −300 = 0xFED4.
    golden_cmd(
        Command::Motion {
            linear: 0.5,
            angular: -0.3,
        },
        0x111,
        [0x01, 0xF4, 0xFE, 0xD4, 0, 0, 0, 0],
    );
    golden_cmd(
        Command::Motion {
            linear: 0.0,
            angular: 0.0,
        },
        0x111,
        [0; 8],
    );
}

#[test]
fn x121_light() {
    golden_cmd(
        Command::Light(Light {
            host_control: true,
            front_mode: LightMode::Custom,
            front_brightness: 50,
            count: 7,
        }),
        0x121,
        [0x01, 0x03, 0x32, 0, 0, 0, 0, 0x07],
    );
}

#[test]
fn x121_x231_every_light_mode() {
    // B1 is the mode byte: off 0x00, on 0x01, breathing 0x02, custom 0x03.
    for (mode, byte) in [
        (LightMode::Off, 0x00),
        (LightMode::On, 0x01),
        (LightMode::Breathing, 0x02),
        (LightMode::Custom, 0x03),
    ] {
        let light = Light {
            host_control: true,
            front_mode: mode,
            front_brightness: 100,
            count: 0xFF,
        };
        golden_cmd(
            Command::Light(light),
            0x121,
            [0x01, byte, 0x64, 0, 0, 0, 0, 0xFF],
        );
        assert_eq!(
            golden_fb(
                Feedback::LightState(light),
                0x231,
                [0x01, byte, 0x64, 0, 0, 0, 0, 0xFF]
            ),
            Feedback::LightState(light)
        );
        assert_eq!(LightMode::from_byte(byte), Some(mode));
    }
    assert_eq!(LightMode::ALL.map(LightMode::to_byte), [0, 1, 2, 3]);
}

#[test]
fn x121_released_to_the_base() {
    // B0 = 0x00: the base controls its lights again.
    golden_cmd(
        Command::Light(Light {
            host_control: false,
            front_mode: LightMode::Off,
            front_brightness: 0,
            count: 1,
        }),
        0x121,
        [0x00, 0x00, 0x00, 0, 0, 0, 0, 0x01],
    );
}

#[test]
fn x121_x231_refuse_undefined_bytes_and_short_payloads() {
    let c = Codec::default();
    for id in [0x121, 0x231] {
        let decode = |bytes: [u8; 8], len: u8| {
            let f = Frame::standard_short(id, bytes, len);
            if id == 0x121 {
                c.decode_command(&f).map(|_| ())
            } else {
                c.decode_feedback(&f).map(|_| ())
            }
        };
        assert_eq!(
            decode([0x01, 0x04, 0, 0, 0, 0, 0, 0], 8),
            Err(ProtocolError::InvalidValue {
                field: "light.front_mode",
                raw: 0x04
            })
        );
        assert_eq!(
            decode([0x01, 0x03, 101, 0, 0, 0, 0, 0], 8),
            Err(ProtocolError::InvalidValue {
                field: "light.front_brightness",
                raw: 101
            })
        );
        assert_eq!(
            decode([0x02, 0x01, 0, 0, 0, 0, 0, 0], 8),
            Err(ProtocolError::InvalidValue {
                field: "light.enable",
                raw: 0x02
            })
        );
        assert_eq!(
            decode([0x01, 0x01, 0, 0, 0, 0, 0, 0], 2),
            Err(ProtocolError::ShortFrame {
                id,
                len: 2,
                need: 3
            })
        );
    }
    let too_bright = Light {
        host_control: true,
        front_mode: LightMode::Custom,
        front_brightness: 101,
        count: 0,
    };
    assert_eq!(
        c.encode_command(&Command::Light(too_bright)),
        Err(ProtocolError::OutOfRange {
            field: "light.front_brightness",
            value: 101.0
        })
    );
    assert!(
        c.encode_feedback(&Feedback::LightState(too_bright))
            .is_err()
    );
}

#[test]
fn x421_control_mode_both_dlcs() {
    golden_cmd(
        Command::SetControlMode(ControlMode::CanCommand),
        0x421,
        [0x01, 0, 0, 0, 0, 0, 0, 0],
    );
    let one = Codec::new(ProtocolOptions {
        control_frame_dlc: ShortFrameDlc::One,
        ..ProtocolOptions::default()
    });
    golden_cmd_with(
        one,
        Command::SetControlMode(ControlMode::CanCommand),
        Frame::standard_short(0x421, [0x01, 0, 0, 0, 0, 0, 0, 0], 1),
    );
}

#[test]
fn x441_every_fault_clear_code() {
    for (target, byte) in [
        (FaultClearTarget::All, 0x00),
        (FaultClearTarget::Motor1, 0x01),
        (FaultClearTarget::Motor2, 0x02),
    ] {
        golden_cmd(
            Command::ClearFaults(target),
            0x441,
            [byte, 0, 0, 0, 0, 0, 0, 0],
        );
        let one = Codec::new(ProtocolOptions {
            control_frame_dlc: ShortFrameDlc::One,
            ..ProtocolOptions::default()
        });
        golden_cmd_with(
            one,
            Command::ClearFaults(target),
            Frame::standard_short(0x441, [byte, 0, 0, 0, 0, 0, 0, 0], 1),
        );
    }
    assert!(FaultClearTarget::All.covers(1) && FaultClearTarget::All.covers(2));
    assert!(FaultClearTarget::Motor1.covers(1) && !FaultClearTarget::Motor1.covers(2));
    assert!(!FaultClearTarget::Motor2.covers(1) && FaultClearTarget::Motor2.covers(2));
}

#[test]
fn x441_refuses_undefined_codes_and_empty_payloads() {
    let c = Codec::default();
    for raw in [0x03u8, 0x10, 0xFF] {
        assert_eq!(
            c.decode_command(&Frame::standard8(0x441, [raw, 0, 0, 0, 0, 0, 0, 0])),
            Err(ProtocolError::InvalidValue {
                field: "fault_clear",
                raw: raw.into()
            })
        );
    }
    assert_eq!(
        c.decode_command(&Frame::standard_short(0x441, [0; 8], 0)),
        Err(ProtocolError::ShortFrame {
            id: 0x441,
            len: 0,
            need: 1
        })
    );
}

#[test]
fn x131_x141_are_not_tracer_frames() {
    // Braking and motion-mode set are unused on the Tracer (AGILEX_CAN.md B.1).
    let c = Codec::default();
    for id in [0x131u16, 0x141] {
        assert_eq!(
            c.decode_command(&Frame::standard8(id, [0; 8])),
            Err(ProtocolError::UnknownId(id.into()))
        );
    }
}

#[test]
fn version_request_on_either_id() {
    golden_cmd_with(
        Codec::default(),
        Command::VersionRequest,
        Frame::standard_short(0x411, [0x01, 0, 0, 0, 0, 0, 0, 0], 1),
    );
    let alt = Codec::new(ProtocolOptions {
        version_request_id: ids::VERSION_ASCII,
        ..ProtocolOptions::default()
    });
    golden_cmd_with(
        alt,
        Command::VersionRequest,
        Frame::standard_short(0x4A1, [0x01, 0, 0, 0, 0, 0, 0, 0], 1),
    );
}

#[test]
fn x211_system_state() {
    // 24.6 V = 246 = 0x00F6; error 0x0102; count 0x2A.
    let back = golden_fb(
        Feedback::SystemState(SystemState {
            vehicle_state: VehicleState::Normal,
            control_mode: ControlMode::CanCommand,
            battery_voltage: 24.6,
            errors: BaseErrorBits(0x0102),
            count: 0x2A,
        }),
        0x211,
        [0x00, 0x01, 0x00, 0xF6, 0x01, 0x02, 0x00, 0x2A],
    );
    let Feedback::SystemState(s) = back else {
        panic!()
    };
    assert_eq!(
        s.errors.describe(ErrorBitMap::UgvSdk),
        vec!["battery warning", "motor driver error"]
    );
    assert_eq!(
        s.errors.describe(ErrorBitMap::TracerManual),
        vec!["bit 1", "battery under-voltage fault"]
    );
}

#[test]
fn x221_motion_state() {
    // 1.2 m/s = 0x04B0; 0.785 rad/s = 785 = 0x0311.
    golden_fb(
        Feedback::MotionState {
            linear: 1.2,
            angular: 0.785,
        },
        0x221,
        [0x04, 0xB0, 0x03, 0x11, 0, 0, 0, 0],
    );
}

#[test]
fn x231_light_state() {
    golden_fb(
        Feedback::LightState(Light {
            host_control: false,
            front_mode: LightMode::On,
            front_brightness: 0,
            count: 3,
        }),
        0x231,
        [0x00, 0x01, 0x00, 0, 0, 0, 0, 0x03],
    );
}

#[test]
fn x241_rc_state() {
    golden_fb(
        Feedback::RcState(RcState {
            switches: 0xE6,
            sticks: [100, -100, 0, 1],
            var_a: -1,
            count: 9,
        }),
        0x241,
        [0xE6, 0x64, 0x9C, 0x00, 0x01, 0xFF, 0x00, 0x09],
    );
}

#[test]
fn x251_x252_motor_high_speed() {
    // 1500 rpm = 0x05DC; 2.5 A = 25 = 0x0019; −1000 pulses = 0xFFFFFC18.
    let back = golden_fb(
        Feedback::MotorHighSpeed(MotorHighSpeed {
            motor: 1,
            speed: 1500.0 / 60.0 * 2.0 * PI,
            current: 2.5,
            pulses: -1000,
        }),
        0x251,
        [0x05, 0xDC, 0x00, 0x19, 0xFF, 0xFF, 0xFC, 0x18],
    );
    let Feedback::MotorHighSpeed(m) = back else {
        panic!()
    };
    assert!((m.speed - 157.079_632_679).abs() < 1e-6);
    golden_fb(
        Feedback::MotorHighSpeed(MotorHighSpeed {
            motor: 2,
            speed: 0.0,
            current: 0.0,
            pulses: 0,
        }),
        0x252,
        [0; 8],
    );
}

#[test]
fn x261_x262_motor_low_speed() {
    // 24.0 V = 240 = 0x00F0; 40 °C = 0x0028; 45 °C = 0x2D; CAN link lost = bit 4.
    golden_fb(
        Feedback::MotorLowSpeed(MotorLowSpeed {
            motor: 2,
            driver_voltage: 24.0,
            driver_temperature: 40.0,
            motor_temperature: 45.0,
            status: 0x10,
        }),
        0x262,
        [0x00, 0xF0, 0x00, 0x28, 0x2D, 0x10, 0, 0],
    );
}

#[test]
fn x311_odometry() {
    // 12.345 m = 12345 mm = 0x00003039; −0.5 m = −500 = 0xFFFFFE0C.
    golden_fb(
        Feedback::Odometry {
            left: 12.345,
            right: -0.5,
        },
        0x311,
        [0x00, 0x00, 0x30, 0x39, 0xFF, 0xFF, 0xFE, 0x0C],
    );
}

#[test]
fn x361_x362_bms() {
    // 25.3 V = 253 = 0x00FD; −1.5 A = −15 = 0xFFF1; 30.5 °C = 305 = 0x0131.
    golden_fb(
        Feedback::Bms(Bms {
            soc_percent: 87,
            soh_percent: 100,
            voltage: 25.3,
            current: -1.5,
            temperature: 30.5,
        }),
        0x361,
        [0x57, 0x64, 0x00, 0xFD, 0xFF, 0xF1, 0x01, 0x31],
    );
    golden_fb(
        Feedback::BmsStatus([1, 2, 4, 8]),
        0x362,
        [1, 2, 4, 8, 0, 0, 0, 0],
    );
}

#[test]
fn x41a_x4a1_version() {
    golden_fb(
        Feedback::VersionReply([0x0102, 0x0304, 0x0506, 0x0708]),
        0x41A,
        [1, 2, 3, 4, 5, 6, 7, 8],
    );
    golden_fb(
        Feedback::VersionAscii(*b"TRACER-1"),
        0x4A1,
        [0x54, 0x52, 0x41, 0x43, 0x45, 0x52, 0x2D, 0x31],
    );
}

#[test]
fn malformed_frames_give_typed_errors() {
    let c = Codec::default();
    assert_eq!(
        c.decode_feedback(&Frame::standard8(0x999 & 0x7FF, [0; 8])),
        Err(ProtocolError::UnknownId(0x199))
    );
    assert!(matches!(
        c.decode_feedback(&Frame::standard_short(0x311, [0; 8], 7)),
        Err(ProtocolError::ShortFrame { .. })
    ));
    assert!(matches!(
        c.decode_command(&Frame::standard8(0x441, [9, 0, 0, 0, 0, 0, 0, 0])),
        Err(ProtocolError::InvalidValue { .. })
    ));
    assert!(matches!(
        c.encode_command(&Command::Motion {
            linear: 40.0,
            angular: 0.0
        }),
        Err(ProtocolError::OutOfRange { .. })
    ));
    assert!(matches!(
        c.encode_command(&Command::Motion {
            linear: f64::NAN,
            angular: 0.0
        }),
        Err(ProtocolError::OutOfRange { .. })
    ));
}

proptest! {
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
        if let Ok(cmd) = c.decode_command(&f) {
            let again = c.decode_command(&c.encode_command(&cmd).unwrap()).unwrap();
            prop_assert_eq!(again, cmd);
        }
    }
}
