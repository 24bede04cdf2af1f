//! Frame identifiers (before any leader/follower offset).

/// 0x150 motion control 1: e-stop / resume, trajectory and drag-teach control.
pub const MOTION_CTRL_1: u16 = 0x150;
/// 0x151 mode control: control mode, move mode, speed %, MIT switch.
pub const MODE_CTRL: u16 = 0x151;
/// 0x152 end pose X, Y.
pub const END_POSE_XY: u16 = 0x152;
/// 0x153 end pose Z, RX.
pub const END_POSE_Z_RX: u16 = 0x153;
/// 0x154 end pose RY, RZ.
pub const END_POSE_RY_RZ: u16 = 0x154;
/// 0x155 joints 1, 2 (0x156: 3, 4; 0x157: 5, 6).
pub const JOINT_CTRL_12: u16 = 0x155;
/// 0x158 MOVE C point index.
pub const CIRCLE_UPDATE: u16 = 0x158;
/// 0x159 gripper control.
pub const GRIPPER_CTRL: u16 = 0x159;
/// 0x15A MIT control of joint 1 (… 0x15F joint 6).
pub const JOINT_MIT_1: u16 = 0x15A;
/// 0x191 leader arm move-to-home (firmware ≥ V1.7-4).
pub const MASTER_ARM_HOME: u16 = 0x191;
/// 0x470 leader/follower configuration.
pub const MASTER_SLAVE_CONFIG: u16 = 0x470;
/// 0x471 motor enable / disable.
pub const MOTOR_ENABLE: u16 = 0x471;
/// 0x472 query motor angle/speed or acceleration limits.
pub const QUERY_MOTOR_LIMITS: u16 = 0x472;
/// 0x473 reply: motor angle and speed limits.
pub const MOTOR_LIMITS_REPLY: u16 = 0x473;
/// 0x474 set motor angle and speed limits.
pub const SET_MOTOR_LIMITS: u16 = 0x474;
/// 0x475 joint configuration: zero, max acceleration, clear error.
pub const JOINT_CONFIG: u16 = 0x475;
/// 0x476 response to a 0x47x set command (arm → host); deprecated host response (host → arm).
pub const SET_RESPONSE: u16 = 0x476;
/// 0x477 parameter query and configuration.
pub const PARAM_QUERY: u16 = 0x477;
/// 0x478 reply: end-effector velocity and acceleration parameters.
pub const END_VEL_ACC_REPLY: u16 = 0x478;
/// 0x479 set end-effector velocity and acceleration parameters.
pub const SET_END_VEL_ACC: u16 = 0x479;
/// 0x47A collision protection levels.
pub const CRASH_PROTECTION: u16 = 0x47A;
/// 0x47B reply: collision protection levels.
pub const CRASH_PROTECTION_REPLY: u16 = 0x47B;
/// 0x47C reply: maximum joint acceleration.
pub const MAX_ACCEL_REPLY: u16 = 0x47C;
/// 0x47D gripper / teach pendant parameters.
pub const GRIPPER_TEACH_PARAMS: u16 = 0x47D;
/// 0x47E reply: gripper / teach pendant parameters.
pub const GRIPPER_TEACH_PARAMS_REPLY: u16 = 0x47E;
/// 0x481 per-joint end-effector velocity/acceleration, joint 1 (… 0x486 joint 6).
pub const JOINT_END_VEL_ACC_1: u16 = 0x481;
/// 0x4AF firmware version request (host → arm) and reply chunks (arm → host).
pub const FIRMWARE: u16 = 0x4AF;
/// 0x2A1 arm status.
pub const ARM_STATUS: u16 = 0x2A1;
/// 0x2A2 end pose X, Y feedback.
pub const FB_END_POSE_XY: u16 = 0x2A2;
/// 0x2A3 end pose Z, RX feedback.
pub const FB_END_POSE_Z_RX: u16 = 0x2A3;
/// 0x2A4 end pose RY, RZ feedback.
pub const FB_END_POSE_RY_RZ: u16 = 0x2A4;
/// 0x2A5 joints 1, 2 feedback (0x2A6: 3, 4; 0x2A7: 5, 6).
pub const FB_JOINTS_12: u16 = 0x2A5;
/// 0x2A8 gripper feedback.
pub const FB_GRIPPER: u16 = 0x2A8;
/// 0x251 driver high-speed info, joint 1 (… 0x256).
pub const MOTOR_HIGH_SPEED_1: u16 = 0x251;
/// 0x261 driver low-speed info, joint 1 (… 0x266).
pub const MOTOR_LOW_SPEED_1: u16 = 0x261;

// Not encoded: 0x121 (light control) and 0x422 (CAN-upgrade silent mode) appear only in the
// SDK's identifier table, with no encoder or layout anywhere (AGILEX_CAN.md tags both `?`),
// so this crate does not guess one.
