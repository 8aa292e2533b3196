"""unitree_hg IDL types as cyclonedds (PyPI 0.10.2) dataclasses, written from
/work/shared/robots/g1/DDS.md; plus conversion to the C++ struct bytes the CRC
is computed over (g1_layout).  Runs in .venv-dds only."""

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl.types import array, float32, int16, uint8, uint32

import g1_layout as L


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorCmd_(IdlStruct, typename="unitree_hg.msg.dds_.MotorCmd_"):
    mode: uint8
    q: float32
    dq: float32
    tau: float32
    kp: float32
    kd: float32
    reserve: uint32


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowCmd_(IdlStruct, typename="unitree_hg.msg.dds_.LowCmd_"):
    mode_pr: uint8
    mode_machine: uint8
    motor_cmd: array[MotorCmd_, 35]
    reserve: array[uint32, 4]
    crc: uint32


@dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUState_(IdlStruct, typename="unitree_hg.msg.dds_.IMUState_"):
    quaternion: array[float32, 4]
    gyroscope: array[float32, 3]
    accelerometer: array[float32, 3]
    rpy: array[float32, 3]
    temperature: int16


@dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorState_(IdlStruct, typename="unitree_hg.msg.dds_.MotorState_"):
    mode: uint8
    q: float32
    dq: float32
    ddq: float32
    tau_est: float32
    temperature: array[int16, 2]
    vol: float32
    sensor: array[uint32, 2]
    motorstate: uint32
    reserve: array[uint32, 4]


@dataclass
@annotate.final
@annotate.autoid("sequential")
class LowState_(IdlStruct, typename="unitree_hg.msg.dds_.LowState_"):
    version: array[uint32, 2]
    mode_pr: uint8
    mode_machine: uint8
    tick: uint32
    imu_state: IMUState_
    motor_state: array[MotorState_, 35]
    wireless_remote: array[uint8, 40]
    reserve: array[uint32, 4]
    crc: uint32


def low_cmd_bytes(c: LowCmd_) -> bytes:
    motors = [(m.mode, m.q, m.dq, m.tau, m.kp, m.kd, m.reserve) for m in c.motor_cmd]
    return L.pack_low_cmd(c.mode_pr, c.mode_machine, motors, tuple(c.reserve), c.crc)


def low_state_bytes(s: LowState_) -> bytes:
    i = s.imu_state
    imu = (i.quaternion, i.gyroscope, i.accelerometer, i.rpy, i.temperature)
    motors = [
        (m.mode, m.q, m.dq, m.ddq, m.tau_est, m.temperature[0], m.temperature[1], m.vol,
         m.sensor[0], m.sensor[1], m.motorstate, *m.reserve)
        for m in s.motor_state
    ]
    return L.pack_low_state(s.version, s.mode_pr, s.mode_machine, s.tick, imu, motors,
                            s.wireless_remote, s.reserve, s.crc)


def zero_low_cmd() -> LowCmd_:
    return LowCmd_(
        mode_pr=0, mode_machine=0,
        motor_cmd=[MotorCmd_(mode=0, q=0.0, dq=0.0, tau=0.0, kp=0.0, kd=0.0, reserve=0) for _ in range(35)],
        reserve=[0, 0, 0, 0], crc=0,
    )


def lo_config(interface: str = "lo") -> str:
    """Cyclone config naming the interface; on `lo` Cyclone then disables multicast
    and discovers peers by unicast (DDS.md)."""
    return ("<CycloneDDS><Domain Id=\"any\"><General><Interfaces>"
            f"<NetworkInterface name=\"{interface}\"/>"
            "</Interfaces></General></Domain></CycloneDDS>")
