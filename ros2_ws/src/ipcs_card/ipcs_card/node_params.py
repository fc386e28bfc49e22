"""Node parameters shared by the two ends of the bus (the driver and the simulated rig).

The CAN bus is chosen by parameters only (can_interface, can_channel, can_bitrate), and the card
protocol by the `card_protocol.*` keys, so a YAML file can describe a real card:

    card_protocol:
      node_id: 1
      sync_id: -1          # -1: the card samples on its own clock (no SYNC); else the SYNC ID
      command_id: -1       # -1 for any ID: CANopen's default for node_id

The sample rate is not a protocol key: it is the rig parameters' hardware.sample_rate_hz.
"""

from __future__ import annotations

from typing import Any

import can

from ipcs_common.parameters import ParameterError, ParamSpec, in_range, integer_in, one_of
from ipcs_common.runner import StartupError
from ipcs_model.params import RigParams, RigParamsError, load_rig_params

from .protocol import CardProtocolConfig, CardProtocolError

DEFAULT_CAN_CHANNEL = "ws://127.0.0.1:54701/"     # python-can-remote's default port on loopback
_ID_KEYS = ("nmt_id", "sync_id", "sample_xy_id", "sample_angles_id", "command_id", "heartbeat_id", "fault_id")


def _integer(low: int, high: int):
    return integer_in(low, high)


def bus_specs() -> list[ParamSpec]:
    return [
        ParamSpec("rig_params_file", "", "rig parameter YAML ('' = the paper's values)"),
        ParamSpec("can_interface", "remote", "python-can interface: remote, socketcan, pcan, kvaser, virtual, ...",
                  lambda v: bool(v.strip()), "must not be empty"),
        ParamSpec("can_channel", DEFAULT_CAN_CHANNEL, "python-can channel (remote: ws://HOST:PORT/, socketcan: can0, "
                  "pcan: PCAN_USBBUS1)", lambda v: bool(v.strip()), "must not be empty"),
        ParamSpec("can_bitrate", 0, "bit/s passed to the interface (0: leave the interface's setting)",
                  _integer(0, 8_000_000), "must be 0 or a bit rate up to 8 Mbit/s"),
    ]


def card_protocol_specs() -> list[ParamSpec]:
    specs = [ParamSpec("card_protocol.node_id", 1, "CANopen node ID of the card", _integer(1, 127),
                       "must be an integer in [1, 127]")]
    for key in _ID_KEYS:
        default = -1
        specs.append(ParamSpec(f"card_protocol.{key}", default, "CAN ID (-1: the default for node_id"
                               + ("; for sync_id: no SYNC, the card free-runs)" if key == "sync_id" else ")"),
                               _integer(-1, 0x7FF), "must be -1 or an 11-bit CAN ID in [0, 0x7FF]"))
    specs += [
        ParamSpec("card_protocol.byte_order", "little", "byte order of the payloads", one_of("little", "big"),
                  "must be 'little' or 'big'"),
        ParamSpec("card_protocol.count_bytes", 3, "bytes per encoder count on the wire", integer_in(2, 3),
                  "must be 2 or 3"),
        ParamSpec("card_protocol.heartbeat_period_s", 0.1, "card heartbeat period",
                  in_range(0.0, 10.0, low_open=True, unit="s")),
        ParamSpec("card_protocol.max_sample_gap", 10, "lost samples still accepted", _integer(1, 127),
                  "must be an integer in [1, 127]"),
        ParamSpec("card_protocol.max_sequence_gap", 10, "lost commands still accepted", _integer(1, 127),
                  "must be an integer in [1, 127]"),
        ParamSpec("card_protocol.max_cart_count_step", 4000, "largest cart encoder step per sample",
                  _integer(1, 1 << 22), "must be a positive integer"),
        ParamSpec("card_protocol.max_angle_count_step", 360, "largest angle encoder step per sample",
                  _integer(1, 1 << 22), "must be a positive integer"),
    ]
    return specs


def load_params_file(path: str) -> RigParams:
    try:
        return load_rig_params(path or None)
    except RigParamsError as exc:
        raise ParameterError(f"parameter 'rig_params_file': {exc}") from None


def card_protocol_from(values: dict[str, Any], params: RigParams) -> CardProtocolConfig:
    """The CardProtocolConfig described by the `card_protocol.*` values (-1 IDs follow node_id)."""
    prefix = "card_protocol."
    mapping = {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}
    for key in _ID_KEYS:
        if mapping.get(key, -1) == -1:
            mapping.pop(key, None)
    if values.get(prefix + "sync_id", -1) == -1:
        mapping["sync_id"] = None
    mapping["sample_rate_hz"] = float(params.hardware.sample_rate_hz)
    try:
        return CardProtocolConfig.from_mapping(mapping)
    except CardProtocolError as exc:
        raise ParameterError(str(exc).replace("card protocol key '", "parameter 'card_protocol.")) from None


def open_bus(interface: str, channel: str, bitrate: int = 0) -> can.BusABC:
    """The python-can bus the parameters name; StartupError (one line) if it cannot be opened."""
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(**kwargs)
    except Exception as exc:  # python-can raises many types (CanError, OSError, ImportError, ...)
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise StartupError(f"cannot open the CAN bus (interface '{interface}', channel '{channel}'): "
                           f"{reason}") from None
