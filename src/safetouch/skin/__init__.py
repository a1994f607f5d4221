"""The artificial skin: foam pad physics, the board protocol, the serial link, touch
decoding and cuff contacts (paper §2.1–2.2)."""

from safetouch.skin.pad_model import (
    CHANNELS,
    ElectricalParameters,
    FoamParameters,
    PadFault,
    SimulatedSkin,
    Touch,
    contact_resistance,
    force_for_resistance,
    ideal_channels,
)
from safetouch.skin.protocol import (
    DecoderStats,
    Frame,
    FrameBatch,
    FrameDecoder,
    crc16_ccitt,
    encode_frame,
    frame_size,
)

__all__ = [
    "CHANNELS",
    "DecoderStats",
    "ElectricalParameters",
    "FoamParameters",
    "Frame",
    "FrameBatch",
    "FrameDecoder",
    "PadFault",
    "SimulatedSkin",
    "Touch",
    "contact_resistance",
    "crc16_ccitt",
    "encode_frame",
    "force_for_resistance",
    "frame_size",
    "ideal_channels",
]
