"""The simulator's changing state as named batched tensors.

Each state is a ``NamedTuple`` of tensors with the same leading batch shape: the pure functions
of :mod:`sadrl.envs.dynamics`, :mod:`sadrl.envs.traffic` and the environment's compiled step
take and return them (``torch.compile`` traces named tuples as plain tensors), and
``state._replace(v=...)`` updates a field. In the environment's tensordict the same names are
keys: ``("state", "ego", "x")``, ``("state", "t")``, ... (:meth:`HighwayState.from_tensordict`,
:meth:`HighwayState.to_dict`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from torch import Tensor

__all__ = ["EgoState", "TrafficState", "HighwayState"]


class EgoState(NamedTuple):
    """The ego's state in CommonRoad's kinematic single-track model (KS), each field ``(...)`` float.

    The fields are CommonRoad's ``x = [s_x, s_y, delta, v, psi]`` in that order, with the rear
    axle as the reference point (``vehicleModels_commonRoad.pdf``), so ``EgoState(*x.unbind(-1))``
    reads a CommonRoad state vector.

    Attributes:
        x: rear axle x [m] (``s_x``).
        y: rear axle y [m] (``s_y``).
        steer: steering angle [rad] (``delta``), positive to the left.
        v: speed [m/s] (``v``).
        yaw: heading [rad] (``psi``).
    """

    x: Tensor
    y: Tensor
    steer: Tensor
    v: Tensor
    yaw: Tensor

    @classmethod
    def from_tensordict(cls, td: Mapping) -> "EgoState":
        """The fields of ``td`` (a tensordict or dict with these keys, e.g. ``td["state", "ego"]``)."""
        return cls(*(td[k] for k in cls._fields))


class TrafficState(NamedTuple):
    """Other vehicles at some steps, each field of the same shape ``(...)`` (e.g. ``(B, K)``).

    Attributes:
        x: centre x [m], float.
        y: centre y [m], float.
        cos_yaw: cosine of the heading, float (the heading is kept as its cosine and sine,
            computed once from the recording, for the box overlap tests).
        sin_yaw: sine of the heading, float.
        v: speed [m/s], float.
        length: body length [m], float.
        width: body width [m], float.
        valid: bool, the vehicle is present.
        s: arc length of the centre along the scenario's reference lane [m], float.
        d: lateral offset from the reference lane, positive left [m], float.
        lane: long, index of the lane the centre is on (0 = leftmost, -1 off every lane).
    """

    x: Tensor
    y: Tensor
    cos_yaw: Tensor
    sin_yaw: Tensor
    v: Tensor
    length: Tensor
    width: Tensor
    valid: Tensor
    s: Tensor
    d: Tensor
    lane: Tensor


class HighwayState(NamedTuple):
    """What changes in :class:`~sadrl.envs.HighwayEnv` from step to step, ``B`` sub-envs.

    Under ``"state"`` in the environment's tensordict, one key per field (``"ego"`` a
    sub-tensordict of :class:`EgoState`'s fields).

    Attributes:
        ego: :class:`EgoState`, each field ``(B,)`` float32.
        accel: ``(B,)`` float32, the ego's realised acceleration over the last step [m/s^2].
        still: ``(B,)`` float32, how long the ego has stood (speed below the standstill speed) [s].
        s: ``(B,)`` float32, arc length of the ego's centre along the reference lane [m].
        t: ``(B,)`` long, the step (0 at reset).
        scenario: ``(B,)`` long, the scenario each sub-env plays.
        hint: ``(B, L)`` long, a segment of each lane near the ego (where the next step's
            projection searches).
        reactive: the followers driving by IDM instead of their recordings
            (:class:`~sadrl.envs.reactive.ReactiveState`, fields ``(B, R)``), None in open-loop
            replay (the default); in the tensordict under ``("state", "reactive")`` only when on.
    """

    ego: EgoState
    accel: Tensor
    still: Tensor
    s: Tensor
    t: Tensor
    scenario: Tensor
    hint: Tensor
    reactive: "ReactiveState | None" = None

    @classmethod
    def from_tensordict(cls, td: Mapping) -> "HighwayState":
        """The state under ``td`` (e.g. ``tensordict["state"]``)."""
        from sadrl.envs.reactive import ReactiveState

        reactive = (ReactiveState(*(td["reactive"][k] for k in ReactiveState._fields))
                    if "reactive" in td.keys() else None)
        return cls(EgoState.from_tensordict(td["ego"]), *(td[k] for k in cls._fields[1:-1]), reactive)

    def to_dict(self) -> dict:
        """The fields as a nested dict (``"ego"`` a dict of :class:`EgoState`'s fields, ``"reactive"``
        one of :class:`~sadrl.envs.reactive.ReactiveState`'s where on), for a tensordict."""
        out = {"ego": self.ego._asdict(), **{k: getattr(self, k) for k in self._fields[1:-1]}}
        if self.reactive is not None:
            out["reactive"] = self.reactive._asdict()
        return out
