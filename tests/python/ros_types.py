"""Cyclone DDS (IDL) mirrors of the suite's ROS 2 messages, with the DDS type names rmw uses
(`pkg::msg::dds_::Name_`). Written independently from the Rust side, from the .msg files."""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as t


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class VehicleState(IdlStruct, typename="longicontrol_msgs::msg::dds_::VehicleState_"):
    header: Header = field(default_factory=Header)
    episode: t.uint32 = 0
    step: t.uint32 = 0
    position: t.float64 = 0.0
    velocity: t.float64 = 0.0
    acceleration: t.float64 = 0.0
    prev_acceleration: t.float64 = 0.0
    jerk: t.float64 = 0.0
    power: t.float64 = 0.0
    energy: t.float64 = 0.0
    reward: t.float64 = 0.0
    reward_forward: t.float64 = 0.0
    reward_energy: t.float64 = 0.0
    reward_jerk: t.float64 = 0.0
    reward_safe: t.float64 = 0.0
    energy_factor: t.float64 = 0.0
    speeding: bool = False
    terminated: bool = False
    truncated: bool = False


@dataclass
class TruncatedVehicleState(IdlStruct, typename="longicontrol_msgs::msg::dds_::VehicleState_"):
    """Same DDS type name, only the first fields: its samples are truncated payloads."""

    header: Header = field(default_factory=Header)
    episode: t.uint32 = 0
    step: t.uint32 = 0


@dataclass
class SpeedLimitPreview(IdlStruct, typename="longicontrol_msgs::msg::dds_::SpeedLimitPreview_"):
    header: Header = field(default_factory=Header)
    episode: t.uint32 = 0
    step: t.uint32 = 0
    current_limit: t.float64 = 0.0
    future_limit_1: t.float64 = 0.0
    future_limit_2: t.float64 = 0.0
    future_distance_1: t.float64 = 0.0
    future_distance_2: t.float64 = 0.0
    horizon: t.float64 = 0.0


@dataclass
class AccelerationCommand(IdlStruct, typename="longicontrol_msgs::msg::dds_::AccelerationCommand_"):
    header: Header = field(default_factory=Header)
    episode: t.uint32 = 0
    step: t.uint32 = 0
    action: t.float64 = 0.0
    model_id: str = ""
    fallback: bool = False


@dataclass
class Explanation(IdlStruct, typename="longicontrol_msgs::msg::dds_::Explanation_"):
    header: Header = field(default_factory=Header)
    episode: t.uint32 = 0
    step: t.uint32 = 0
    method: str = ""
    model_id: str = ""
    feature_names: t.sequence[str] = field(default_factory=list)
    feature_values: t.sequence[t.float64] = field(default_factory=list)
    feature_values_normalized: t.sequence[t.float64] = field(default_factory=list)
    shap_values: t.sequence[t.float64] = field(default_factory=list)
    base_value: t.float64 = 0.0
    model_output: t.float64 = 0.0
    policy_action: t.float64 = 0.0
    additivity_residual: t.float64 = 0.0
    background_size: t.uint32 = 0
    compute_time_ms: t.float64 = 0.0
    status: t.uint8 = 0
    status_detail: str = ""


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: t.uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: t.sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: t.sequence[DiagnosticStatus] = field(default_factory=list)


@dataclass
class Log(IdlStruct, typename="rcl_interfaces::msg::dds_::Log_"):
    stamp: Time = field(default_factory=Time)
    level: t.uint8 = 0
    name: str = ""
    msg: str = ""
    file: str = ""
    function: str = ""
    line: t.uint32 = 0
