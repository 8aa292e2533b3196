"""Unitree G1 (unitree_hg) message layout and CRC, written from the fact sheet
/work/shared/robots/g1/DDS.md, independently of the project's Rust code.

Pure Python (no cyclonedds import), so both the stand-in (in .venv-dds) and the
pytest side (in .venv) can use it.

The CRC is computed over the C++ in-memory struct: natural alignment, padding
bytes zero, little-endian.  Layouts (byte offsets):

  MotorCmd_   (28 B): u8 mode @0, pad 3, f32 q @4, dq @8, tau @12, kp @16, kd @20, u32 reserve @24
  LowCmd_   (1004 B): u8 mode_pr @0, u8 mode_machine @1, pad 2, MotorCmd_[35] @4,
                      u32 reserve[4] @984, u32 crc @1000          -> CRC over 250 words
  IMUState_   (56 B): f32 quaternion[4] @0, gyroscope[3] @16, accelerometer[3] @28, rpy[3] @40,
                      i16 temperature @52, pad 2
  MotorState_ (56 B): u8 mode @0, pad 3, f32 q @4, dq @8, ddq @12, tau_est @16,
                      i16 temperature[2] @20, f32 vol @24, u32 sensor[2] @28, u32 motorstate @36,
                      u32 reserve[4] @40
  LowState_ (2092 B): u32 version[2] @0, u8 mode_pr @8, u8 mode_machine @9, pad 2, u32 tick @12,
                      IMUState_ @16, MotorState_[35] @72, u8 wireless_remote[40] @2032,
                      u32 reserve[4] @2072, u32 crc @2088          -> CRC over 522 words
"""

import array
import binascii
import struct

NUM_MOTORS = 35
NUM_JOINTS = 29

# Explicit padding bytes ('x') are packed as zero.
MOTOR_CMD_FMT = "<B3x5fI"
LOW_CMD_FMT = "<BB2x" + MOTOR_CMD_FMT[1:] * NUM_MOTORS + "4I" + "I"
IMU_FMT = "<4f3f3f3fh2x"
MOTOR_STATE_FMT = "<B3x4f2hf2II4I"
LOW_STATE_FMT = "<2IBB2xI" + IMU_FMT[1:] + MOTOR_STATE_FMT[1:] * NUM_MOTORS + "40B" + "4I" + "I"

assert struct.calcsize(MOTOR_CMD_FMT) == 28
assert struct.calcsize(LOW_CMD_FMT) == 1004
assert struct.calcsize(IMU_FMT) == 56
assert struct.calcsize(MOTOR_STATE_FMT) == 56
assert struct.calcsize(LOW_STATE_FMT) == 2092

LOW_CMD_CRC_WORDS = 250
LOW_STATE_CRC_WORDS = 522
LOW_CMD_CHECK = 0xFE172F9F  # CRC of an all-zero LowCmd_
LOW_STATE_CHECK = 0xD64BB04A  # CRC of an all-zero LowState_

POLY = 0x04C11DB7

# Joints in SDK order (SOURCE.md).
JOINT_NAMES = [
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_joint",
    "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint", "right_knee_joint",
    "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint",
    "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_joint",
    "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
]

# Standing pose in SDK order: BeyondMimic's default (init) pose (SOURCE.md section 4).
STANDING_Q = [
    -0.312, 0.0, 0.0, 0.669, -0.363, 0.0,
    -0.312, 0.0, 0.0, 0.669, -0.363, 0.0,
    0.0, 0.0, 0.0,
    0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
    0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
]
assert len(STANDING_Q) == NUM_JOINTS and len(JOINT_NAMES) == NUM_JOINTS


def f32(x: float) -> float:
    """x rounded to float32 (what travels on the wire)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


# ---------------------------------------------------------------------------
# CRC

def crc32_reference(words) -> int:
    """The CRC exactly as DDS.md describes it, bit by bit: poly 0x04C11DB7, init
    0xFFFFFFFF, each 32-bit word fed bit 31 first, no reflection, no final xor.
    Slow; the self-test checks the fast version against it."""
    crc = 0xFFFFFFFF
    for w in words:
        for bit in range(31, -1, -1):
            top = (crc >> 31) & 1
            crc = (crc << 1) & 0xFFFFFFFF
            if top ^ ((w >> bit) & 1):
                crc ^= POLY
    return crc


_BITREV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _bitrev32(x: int) -> int:
    return int(f"{x:032b}"[::-1], 2)


def crc32_words(data: bytes, nwords: int) -> int:
    """Fast CRC over the first nwords little-endian u32 words of data.

    Feeding word w bit 31 first is feeding its big-endian bytes MSB first, i.e.
    plain MSB-first CRC-32 (CRC-32/MPEG-2) over byte-swapped words.  That equals
    the bit-reversed result of zlib's reflected CRC-32 over the bit-reversed
    bytes (zlib's final xor undone)."""
    a = array.array("I")
    a.frombytes(bytes(data[: 4 * nwords]))
    if array.array("I", [1]).tobytes() == b"\x01\x00\x00\x00":
        a.byteswap()  # to big-endian words
    be = a.tobytes().translate(_BITREV8)
    return _bitrev32(binascii.crc32(be) ^ 0xFFFFFFFF)


def low_cmd_crc(raw: bytes) -> int:
    return crc32_words(raw, LOW_CMD_CRC_WORDS)


def low_state_crc(raw: bytes) -> int:
    return crc32_words(raw, LOW_STATE_CRC_WORDS)


# ---------------------------------------------------------------------------
# Packing from plain values (lists / dicts), independent of cyclonedds.

def pack_low_cmd(mode_pr, mode_machine, motors, reserve=(0, 0, 0, 0), crc=0) -> bytes:
    """motors: 35 tuples (mode, q, dq, tau, kp, kd, reserve)."""
    flat = [mode_pr, mode_machine]
    for m in motors:
        flat.extend(m)
    flat.extend(reserve)
    flat.append(crc)
    return struct.pack(LOW_CMD_FMT, *flat)


def pack_low_state(version, mode_pr, mode_machine, tick, imu, motors, wireless_remote, reserve, crc=0) -> bytes:
    """imu: (quat4, gyro3, acc3, rpy3, temperature); motors: 35 tuples
    (mode, q, dq, ddq, tau_est, temp0, temp1, vol, sensor0, sensor1, motorstate, r0, r1, r2, r3)."""
    flat = list(version) + [mode_pr, mode_machine, tick]
    quat, gyro, acc, rpy, temp = imu
    flat += list(quat) + list(gyro) + list(acc) + list(rpy) + [temp]
    for m in motors:
        flat.extend(m)
    flat += list(wireless_remote) + list(reserve) + [crc]
    return struct.pack(LOW_STATE_FMT, *flat)


def self_test() -> None:
    """Check values from DDS.md, the fast CRC against the bit-by-bit one, and the
    offsets of a few fields."""
    zc = bytes(1004)
    zs = bytes(2092)
    assert crc32_reference([0] * LOW_CMD_CRC_WORDS) == LOW_CMD_CHECK, hex(crc32_reference([0] * 250))
    assert crc32_reference([0] * LOW_STATE_CRC_WORDS) == LOW_STATE_CHECK
    assert low_cmd_crc(zc) == LOW_CMD_CHECK, hex(low_cmd_crc(zc))
    assert low_state_crc(zs) == LOW_STATE_CHECK, hex(low_state_crc(zs))
    # Fast == reference on arbitrary data.
    import random
    rng = random.Random(1)
    for n in (1, 3, 250):
        words = [rng.getrandbits(32) for _ in range(n)]
        raw = struct.pack(f"<{n}I", *words)
        assert crc32_words(raw, n) == crc32_reference(words)
    # Offsets: mode_machine at 1, motor_cmd[1].q at 4+28+4, crc at 1000; LowState_ tick at 12,
    # motor_state[0].q at 76, crc at 2088.
    motors = [(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)] * NUM_MOTORS
    motors = list(motors)
    motors[1] = (0, 1.0, 0.0, 0.0, 0.0, 0.0, 0)
    raw = pack_low_cmd(0, 5, motors, crc=0xAABBCCDD)
    assert raw[1] == 5 and struct.unpack_from("<f", raw, 36)[0] == 1.0
    assert struct.unpack_from("<I", raw, 1000)[0] == 0xAABBCCDD
    ms = [(0,) + (0.0,) * 4 + (0, 0) + (0.0,) + (0,) * 7] * NUM_MOTORS
    ms = list(ms)
    ms[0] = (0, 2.0) + (0.0,) * 3 + (0, 0) + (0.0,) + (0,) * 7
    raw = pack_low_state((0, 0), 0, 5, 77, ((0.0,) * 4, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0), ms,
                         [0] * 40, (0,) * 4, crc=0x11223344)
    assert struct.unpack_from("<I", raw, 12)[0] == 77 and raw[9] == 5
    assert struct.unpack_from("<f", raw, 76)[0] == 2.0
    assert struct.unpack_from("<I", raw, 2088)[0] == 0x11223344


if __name__ == "__main__":
    self_test()
    print("g1_layout self-test ok: LowCmd_ 1004 B crc(0)=%#010x, LowState_ 2092 B crc(0)=%#010x"
          % (low_cmd_crc(bytes(1004)), low_state_crc(bytes(2092))))
