"""The drive's encoder: quantised slider position mapped to the door angle."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.core.validation import values_of
from powerassist.systems.door.door_apparatus import DoorPlantParameters
from powerassist.systems.door.door_linkage import quantize_entry
from powerassist.systems.ports import SystemTemplate, errors_named, eval_scalar


@SystemTemplate.define("DoorEncoder_", T_list=[float, AutoDiffXd])
def DoorEncoder_(T):
    """Encoder-only sensing (thesis Sec. 4.1): the linear scale or motor encoder, as a door angle.

    ``measured_door_angle = theta1(round(s / q) q)``: the slider position quantised to the
    encoder resolution ``q``, then the linkage's inverse kinematics.

    Ports
    -----
    Input ``slider_position``: m along the rail.
    Output ``measured_door_angle``: rad.

    Parameters
    ----------
    params : DoorPlantParameters
        Linkage and ``encoder_resolution`` (m per count).
    quantize : bool
        False drops the quantisation (used for linearisation; quantisation has no derivative).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, params: DoorPlantParameters, quantize: bool = True, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._p = params
            self._quantize = bool(quantize)
            self._ref = float(np.radians(np.mean(params.angle_range_deg)))
            self._slider = self.DeclareVectorInputPort("slider_position", 1)
            self.DeclareVectorOutputPort("measured_door_angle", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, other._quantize, converter=converter)

        def _calc(self, context, output):
            s = eval_scalar(self, self._slider, context)
            if self._quantize:
                s = quantize_entry(
                    s if type(s) is float else float(values_of(s)), self._p.encoder_resolution
                )
            with errors_named(self, context, "mapping slider_position to the door angle"):
                output.SetAtIndex(0, self._p.linkage.door_angle(s, self._ref))

    return Impl


#: The float instantiation.
DoorEncoder = DoorEncoder_[None]
