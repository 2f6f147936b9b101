//! The object dictionary entries our master reads and writes, by CiA 301 / CiA 402 index.

/// 0x1000 device type (UNSIGNED32): bits 0-15 the device profile, 402 for a drive; bits 16-23
/// its type (0x02 servo drive).
pub const DEVICE_TYPE: u16 = 0x1000;
/// 0x1001 error register (UNSIGNED8).
pub const ERROR_REGISTER: u16 = 0x1001;
/// 0x1008 manufacturer device name (VISIBLE_STRING).
pub const DEVICE_NAME: u16 = 0x1008;
/// 0x1016 consumer heartbeat time (ARRAY of UNSIGNED32: node << 16 | time in ms).
pub const HEARTBEAT_CONSUMER: u16 = 0x1016;
/// 0x1017 producer heartbeat time (UNSIGNED16, ms; 0 = off).
pub const HEARTBEAT_PRODUCER: u16 = 0x1017;
/// 0x1018 identity (RECORD: 1 vendor ID, 2 product code, 3 revision, 4 serial number).
pub const IDENTITY: u16 = 0x1018;
/// 0x1029 error behaviour (ARRAY of UNSIGNED8; sub 1 communication error: 0 to
/// Pre-operational, 1 no change, 2 to Stopped).
pub const ERROR_BEHAVIOUR: u16 = 0x1029;
/// 0x1400 + n RPDO communication parameter (sub 1 COB-ID, 2 transmission type, 5 event timer
/// in ms: the deadline monitoring of a receive PDO).
pub const RPDO_COMMUNICATION: u16 = 0x1400;
/// 0x1600 + n RPDO mapping (sub 0 count, 1-8 entries).
pub const RPDO_MAPPING: u16 = 0x1600;
/// 0x1800 + n TPDO communication parameter (sub 1 COB-ID, 2 transmission type, 5 event timer).
pub const TPDO_COMMUNICATION: u16 = 0x1800;
/// 0x1A00 + n TPDO mapping (sub 0 count, 1-8 entries).
pub const TPDO_MAPPING: u16 = 0x1A00;
/// 0x6007 abort connection option code (INTEGER16; 2 = disable voltage, 3 = quick stop).
pub const ABORT_CONNECTION: u16 = 0x6007;
/// 0x603F error code (UNSIGNED16): the drive's last error.
pub const ERROR_CODE: u16 = 0x603F;
/// 0x6040 controlword (UNSIGNED16).
pub const CONTROLWORD: u16 = 0x6040;
/// 0x6041 statusword (UNSIGNED16).
pub const STATUSWORD: u16 = 0x6041;
/// 0x605A quick stop option code (INTEGER16; 2 = quick stop ramp, then switch on disabled).
pub const QUICK_STOP_OPTION: u16 = 0x605A;
/// 0x6060 modes of operation (INTEGER8; 10 = cyclic synchronous torque).
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// 0x6061 modes of operation display (INTEGER8).
pub const MODES_DISPLAY: u16 = 0x6061;
/// 0x6064 position actual value (INTEGER32, increments).
pub const POSITION_ACTUAL: u16 = 0x6064;
/// 0x606C velocity actual value (INTEGER32, vendor units; ours: milli-rad/s at the motor).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// 0x6071 target torque (INTEGER16, per mille of 0x6076).
pub const TARGET_TORQUE: u16 = 0x6071;
/// 0x6072 max torque (UNSIGNED16, per mille of 0x6076).
pub const MAX_TORQUE: u16 = 0x6072;
/// 0x6076 motor rated torque (UNSIGNED32, mN m).
pub const RATED_TORQUE: u16 = 0x6076;
/// 0x6077 torque actual value (INTEGER16, per mille of 0x6076).
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// 0x60B2 torque offset (INTEGER16, per mille of 0x6076).
pub const TORQUE_OFFSET: u16 = 0x60B2;

/// 0x6060 value of cyclic synchronous torque mode.
pub const MODE_CST: i8 = 10;
/// 0x6007 value: quick stop on a lost connection.
pub const ABORT_QUICK_STOP: i16 = 3;
/// 0x6007 value: disable voltage on a lost connection (torque off at once, Switch On
/// Disabled).
pub const ABORT_DISABLE_VOLTAGE: i16 = 2;
/// 0x1029 sub 1 value: a communication error takes the node to Stopped.
pub const ERROR_TO_STOPPED: u8 = 2;
/// Transmission type: synchronous, on every SYNC.
pub const EVERY_SYNC: u8 = 1;
/// Bit 31 of a PDO's COB-ID entry: the PDO is not valid (off while its mapping is written).
pub const PDO_INVALID: u32 = 0x8000_0000;
