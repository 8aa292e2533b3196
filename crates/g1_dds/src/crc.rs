//! The CRC the G1 checks: Unitree's `crc32_core` over the C++ in-memory
//! struct (natural alignment, padding zero), not over the CDR bytes
//! (../shared/robots/g1/DDS.md). Both layouts are packed here into a stack
//! buffer, so computing a CRC allocates nothing.

use crate::idl::{ImuState, LowCmd, LowState, MotorCmd, MotorState};

/// `sizeof(LowCmd_)` in C++.
pub const LOW_CMD_BYTES: usize = 1004;
/// `sizeof(LowState_)` in C++.
pub const LOW_STATE_BYTES: usize = 2092;
const MOTOR_CMD_BYTES: usize = 28;
const MOTOR_STATE_BYTES: usize = 56;
const IMU_BYTES: usize = 56;

/// CRC-32, polynomial 0x04C11DB7, initial 0xFFFFFFFF, MSB first, no
/// reflection, no final XOR, over 32-bit words fed bit 31 first.
pub fn crc32_words(words: impl IntoIterator<Item = u32>) -> u32 {
    const POLY: u32 = 0x04c1_1db7;
    let mut crc = 0xffff_ffffu32;
    for data in words {
        for bit in (0..32).rev() {
            let top = crc & 0x8000_0000 != 0;
            crc <<= 1;
            if top {
                crc ^= POLY;
            }
            if data >> bit & 1 != 0 {
                crc ^= POLY;
            }
        }
    }
    crc
}

/// CRC of the little-endian words of `bytes` (its length a multiple of 4).
fn crc_of_bytes(bytes: &[u8]) -> u32 {
    crc32_words(
        bytes
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]])),
    )
}

/// Writes fields at their C++ offsets into a zeroed buffer.
struct Packer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Packer<'_> {
    fn align(&mut self, to: usize) {
        self.at = self.at.div_ceil(to) * to;
    }
    fn bytes<const N: usize>(&mut self, b: [u8; N], align: usize) {
        self.align(align);
        self.buf[self.at..self.at + N].copy_from_slice(&b);
        self.at += N;
    }
    fn u8(&mut self, v: u8) {
        self.bytes(v.to_le_bytes(), 1);
    }
    fn i16(&mut self, v: i16) {
        self.bytes(v.to_le_bytes(), 2);
    }
    fn u32(&mut self, v: u32) {
        self.bytes(v.to_le_bytes(), 4);
    }
    fn f32(&mut self, v: f32) {
        self.bytes(v.to_le_bytes(), 4);
    }
    /// Skips to the end of a struct of `size` bytes that began at `start`.
    fn end_struct(&mut self, start: usize, size: usize) {
        debug_assert!(self.at <= start + size);
        self.at = start + size;
    }
}

fn pack_motor_cmd(p: &mut Packer<'_>, m: &MotorCmd) {
    p.align(4);
    let start = p.at;
    p.u8(m.mode);
    for v in [m.q, m.dq, m.tau, m.kp, m.kd] {
        p.f32(v);
    }
    p.u32(m.reserve);
    p.end_struct(start, MOTOR_CMD_BYTES);
}

fn pack_imu(p: &mut Packer<'_>, imu: &ImuState) {
    p.align(4);
    let start = p.at;
    for v in imu
        .quaternion
        .iter()
        .chain(&imu.gyroscope)
        .chain(&imu.accelerometer)
        .chain(&imu.rpy)
    {
        p.f32(*v);
    }
    p.i16(imu.temperature);
    p.end_struct(start, IMU_BYTES);
}

fn pack_motor_state(p: &mut Packer<'_>, m: &MotorState) {
    p.align(4);
    let start = p.at;
    p.u8(m.mode);
    for v in [m.q, m.dq, m.ddq, m.tau_est] {
        p.f32(v);
    }
    p.i16(m.temperature[0]);
    p.i16(m.temperature[1]);
    p.f32(m.vol);
    for v in m.sensor {
        p.u32(v);
    }
    p.u32(m.motorstate);
    for v in m.reserve {
        p.u32(v);
    }
    p.end_struct(start, MOTOR_STATE_BYTES);
}

/// The CRC a `LowCmd_` must carry (over everything but `crc`).
pub fn low_cmd_crc(cmd: &LowCmd) -> u32 {
    let mut buf = [0u8; LOW_CMD_BYTES];
    let mut p = Packer {
        buf: &mut buf,
        at: 0,
    };
    p.u8(cmd.mode_pr);
    p.u8(cmd.mode_machine);
    for m in &cmd.motor_cmd {
        pack_motor_cmd(&mut p, m);
    }
    for v in cmd.reserve {
        p.u32(v);
    }
    debug_assert_eq!(p.at, LOW_CMD_BYTES - 4);
    crc_of_bytes(&buf[..LOW_CMD_BYTES - 4])
}

/// The CRC a `LowState_` must carry (over everything but `crc`).
pub fn low_state_crc(state: &LowState) -> u32 {
    let mut buf = [0u8; LOW_STATE_BYTES];
    let mut p = Packer {
        buf: &mut buf,
        at: 0,
    };
    p.u32(state.version[0]);
    p.u32(state.version[1]);
    p.u8(state.mode_pr);
    p.u8(state.mode_machine);
    p.u32(state.tick);
    pack_imu(&mut p, &state.imu_state);
    for m in &state.motor_state {
        pack_motor_state(&mut p, m);
    }
    for v in state.wireless_remote {
        p.u8(v);
    }
    for v in state.reserve {
        p.u32(v);
    }
    debug_assert_eq!(p.at, LOW_STATE_BYTES - 4);
    crc_of_bytes(&buf[..LOW_STATE_BYTES - 4])
}

impl LowCmd {
    /// Sets `crc` from the other fields.
    pub fn seal(&mut self) {
        self.crc = low_cmd_crc(self);
    }
    /// The CRC matches the other fields.
    pub fn crc_ok(&self) -> bool {
        self.crc == low_cmd_crc(self)
    }
}

impl LowState {
    /// Sets `crc` from the other fields.
    pub fn seal(&mut self) {
        self.crc = low_state_crc(self);
    }
    /// The CRC matches the other fields.
    pub fn crc_ok(&self) -> bool {
        self.crc == low_state_crc(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check values of ../shared/robots/g1/DDS.md (from Unitree's SDK).
    #[test]
    fn all_zero_messages_match_the_sdk_check_values() {
        assert_eq!(low_cmd_crc(&LowCmd::default()), 0xfe17_2f9f);
        assert_eq!(low_state_crc(&LowState::default()), 0xd64b_b04a);
    }

    /// A straightforward bitwise CRC over a byte slice, MSB first, as an
    /// independent reference for the word-wise one.
    fn reference(bytes: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for w in bytes.chunks_exact(4) {
            let word = u32::from_le_bytes([w[0], w[1], w[2], w[3]]);
            for i in 0..32 {
                let bit = (word >> (31 - i)) & 1;
                let top = (crc >> 31) & 1;
                crc <<= 1;
                if top ^ bit == 1 {
                    crc ^= 0x04c1_1db7;
                }
            }
        }
        crc
    }

    proptest::proptest! {
        #[test]
        fn word_crc_matches_the_reference(bytes in proptest::collection::vec(0u8.., 0..64)) {
            let n = bytes.len() / 4 * 4;
            proptest::prop_assert_eq!(crc_of_bytes(&bytes[..n]), reference(&bytes[..n]));
        }

        /// Every field reaches the CRC (a changed joint target changes it).
        #[test]
        fn every_motor_field_is_covered(slot in 0usize..35, field in 0usize..7, v in 1u32..) {
            let mut cmd = LowCmd::default();
            let m = &mut cmd.motor_cmd[slot];
            match field {
                0 => m.mode = v as u8 | 1,
                1 => m.q = f32::from_bits(v),
                2 => m.dq = f32::from_bits(v),
                3 => m.tau = f32::from_bits(v),
                4 => m.kp = f32::from_bits(v),
                5 => m.kd = f32::from_bits(v),
                _ => m.reserve = v,
            }
            proptest::prop_assert_ne!(low_cmd_crc(&cmd), low_cmd_crc(&LowCmd::default()));
        }
    }

    #[test]
    fn seal_and_check() {
        let mut s = LowState {
            mode_machine: 5,
            ..LowState::default()
        };
        s.motor_state[3].q = 0.5;
        s.imu_state.temperature = 40;
        s.seal();
        assert!(s.crc_ok());
        s.motor_state[3].q = 0.25;
        assert!(!s.crc_ok());
    }
}
