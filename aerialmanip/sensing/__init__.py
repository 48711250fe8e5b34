"""Sensing: sensor models (IMU, position fix, heading, encoders), an error-state Kalman
filter, and the :class:`Sensing` object the simulator asks for the stack's state.

Layer: above frames/model/dynamics, below stack and sim (docs/sensing.md).
"""

from .params import (EncoderParams, EstimatorParams, HeadingParams, ImuParams, InertialChannelParams, PositionFixParams,
                     SensingConfig, gnss_fix, mocap_fix, preset, sensing_from_dict)

__all__ = ["EncoderParams", "EstimatorParams", "HeadingParams", "ImuParams", "InertialChannelParams", "PositionFixParams",
           "SensingConfig", "gnss_fix", "mocap_fix", "preset", "sensing_from_dict"]
