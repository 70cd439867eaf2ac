"""The shield: which options are safe now, as an ``action_mask``, and its enforcement.

Lateral rules: no lane change towards a lane that does not exist, below
``min_lane_change_speed``, or where the gap ahead or behind in the target lane is shorter
than ``min_gap`` or closes within ``min_ttc`` seconds. A running lane change is committed:
only options that continue it are allowed; before the ego has crossed into the target lane,
a change whose target gap has become unsafe is aborted (the pilot returns to the lane it left).

Longitudinal rule: each option's short-horizon prediction (the ego with the option's
acceleration, the others at constant speed, along the road) is checked against the vehicles
of the lanes the ego occupies while the option runs (a lane change: the own lane until the
ego's body has left it, the target lane from when it enters); an option that collides is masked wherever another allowed option
does not (where every option collides, those that collide latest stay allowed).

Pure functions of the observation compute the mask (:func:`option_mask`);
:class:`Shield` is the environment transform that writes it and replaces an option outside
it by the safest allowed one.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Unbounded
from torchrl.envs import Transform

from sadrl.envs import observation as ob
from sadrl.envs.dynamics import VEHICLE_TYPE_2, VehicleParams
from sadrl.modules.options import CHANGE_LEFT, CHANGE_RIGHT, KEEP_LANE, LONGITUDINAL, NUM_OPTIONS, OptionConfig
from sadrl.modules.pilot import PILOT_STATE, Pilot, abort_lane_change, pilot_step

__all__ = ["ShieldConfig", "predicted_contact", "crossing_times", "lane_change_safe", "option_mask", "safest_allowed", "Shield"]

_EGO = {name: i for i, name in enumerate(ob.EGO_FEATURES)}
_SLOT = {name: i for i, name in enumerate(ob.NEIGHBOR_SLOTS)}
_NB = {name: i for i, name in enumerate(ob.NEIGHBOR_FEATURES)}


@dataclass(frozen=True)
class ShieldConfig:
    """Thresholds of the shield.

    Attributes:
        min_gap: shortest bumper-to-bumper gap to the target lane's lead and follower for a
            lane change [m].
        min_ttc: shortest time to collision with them (at the current speeds) [s].
        min_lane_change_speed: no lane change starts below this speed [m/s].
        horizon: length of the longitudinal prediction [s].
        samples: times checked within the horizon.
        enabled: if False the mask allows every option and nothing is replaced (the pilot
            still never starts a change towards a missing lane).
    """

    min_gap: float = 5.0
    min_ttc: float = 3.0
    min_lane_change_speed: float = 8.0
    horizon: float = 3.0
    samples: int = 15
    enabled: bool = True

    def __post_init__(self):
        for name in ("min_gap", "min_ttc", "horizon"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ShieldConfig.{name}: must be positive, got {getattr(self, name)}")
        if self.samples < 1:
            raise ValueError(f"ShieldConfig.samples: must be at least 1, got {self.samples}")


def predicted_contact(gap: Tensor, rel_speed: Tensor, present: Tensor, behind: Tensor, ego_v: Tensor,
                      accel: Tensor, times: Tensor) -> Tensor:
    """Whether vehicles at constant speed and the ego driving with ``accel`` meet, over time.

    Args:
        gap: ``(B, M)`` bumper-to-bumper gaps along the road [m].
        rel_speed: ``(B, M)`` the vehicles' speed minus the ego's [m/s].
        present: ``(B, M)`` bool.
        behind: ``(M,)`` bool, the vehicle is behind the ego (else ahead).
        ego_v: ``(B,)`` ego speed [m/s].
        accel: ``(A,)`` ego accelerations to predict [m/s^2]; the speed stops at 0.
        times: ``(K,)`` times checked [s].

    Returns:
        ``(B, A, M, K)`` bool: the gap is closed at that time.
    """
    v0 = ego_v[:, None, None]  # (B, 1, 1)
    a = accel[None, :, None]  # (1, A, 1)
    t = times[None, None, :]  # (1, 1, K)
    # Ego travel beyond constant speed, with the speed stopping at 0: (B, A, K).
    stop = torch.where(a < 0, v0 / (-a).clamp_min(1e-6), torch.inf)
    tt = torch.minimum(t, stop)
    extra = v0 * tt + 0.5 * a * tt * tt - v0 * t
    # Gap over time, (B, A, M, K): ahead it shrinks with the ego's extra travel, behind it grows.
    sign = torch.where(behind, -1.0, 1.0)[None, None, :, None]
    g = gap[:, None, :, None] + sign * (rel_speed[:, None, :, None] * t[..., None, :] - extra[:, :, None, :])
    return (g <= 0) & present[:, None, :, None]


def crossing_times(lane_width: Tensor, ego_width: float, duration: float) -> tuple[Tensor, Tensor]:
    """When a lane change's quintic profile puts the ego's body into the target lane and out of its own.

    Args:
        lane_width: ``(B,)`` [m].
        ego_width: [m].
        duration: the lane change's duration [s].

    Returns:
        ``(enter, leave)`` ``(B,)`` [s] after the change's start.
    """
    tau = torch.linspace(0.0, 1.0, 201, device=lane_width.device, dtype=lane_width.dtype)
    p = tau ** 3 * (10 - 15 * tau + 6 * tau * tau)
    w = lane_width.clamp_min(ego_width + 0.1)
    enter = (0.5 * (w - ego_width) / w).contiguous()
    leave = (0.5 * (w + ego_width) / w).contiguous()
    at = lambda f: tau[torch.searchsorted(p, f).clamp_max(len(tau) - 1)] * duration  # noqa: E731
    return at(enter), at(leave)


def lane_change_safe(gap: Tensor, rel_speed: Tensor, present: Tensor, cfg: ShieldConfig) -> Tensor:
    """Whether the target lane's lead and follower leave room for a change.

    Args:
        gap, rel_speed, present: ``(B, 2)`` of the target lane's lead and follower (in that
            order): gap [m], their speed minus the ego's [m/s], presence.
        cfg: the thresholds.

    Returns:
        ``(B,)`` bool.
    """
    closing = torch.stack((-rel_speed[:, 0], rel_speed[:, 1]), dim=-1)  # > 0: the gap shrinks
    ttc = torch.where(closing > 0, gap / closing.clamp_min(1e-6), torch.inf)
    ok = (gap >= cfg.min_gap) & (ttc >= cfg.min_ttc)
    return (ok | ~present).all(-1)


def _neighbors(neighbors: Tensor, sensor_range: float) -> tuple[Tensor, Tensor, Tensor]:
    gap = neighbors[..., _NB["gap"]] * sensor_range
    rel = neighbors[..., _NB["relative_speed"]] * ob.SPEED_SCALE
    return gap, rel, neighbors[..., _NB["present"]] > 0.5


def option_mask(ego: Tensor, neighbors: Tensor, state: dict[str, Tensor], num_lanes: int, sensor_range: float,
                cfg: ShieldConfig = ShieldConfig(), options: OptionConfig = OptionConfig(),
                ego_width: float = VEHICLE_TYPE_2.width) -> dict[str, Tensor]:
    """The shield's view of every option for each sub-env.

    Each option's prediction looks at the vehicles of the lanes the ego occupies while it
    runs: keep lane, the own lane; a lane change, the own lane until the ego's body has left
    it and the target lane from when the body enters it (times from the quintic profile).

    Args:
        ego: ``(B, F)`` ``("observation", "ego")``.
        neighbors: ``(B, 6, 4)`` ``("observation", "neighbors")``.
        state: the pilot's maneuver state (:data:`~sadrl.modules.pilot.PILOT_STATE`), ``(B,)`` each.
        num_lanes: lanes of the environment's bank.
        sensor_range: the environment's sensor range [m] (the gap's scale).
        cfg: the thresholds.
        options: what the options mean.
        ego_width: [m].

    Returns:
        ``mask`` ``(B, 12)`` bool (at least one option allowed), ``collision_time`` ``(B, 12)``
        predicted first contact [s] (``inf``: none within the horizon), ``abort`` ``(B,)``
        bool: running lane changes to abort.
    """
    B, dev, dt_ = ego.shape[0], ego.device, ego.dtype
    v = ego[:, _EGO["speed"]] * ob.SPEED_SCALE
    lane = (ego[:, _EGO["lane_index"]] * max(num_lanes - 1, 1)).round().long()
    gap, rel, present = _neighbors(neighbors, sensor_range)
    times = torch.linspace(cfg.horizon / cfg.samples, cfg.horizon, cfg.samples, device=dev, dtype=dt_)
    accel = torch.tensor(options.accelerations, device=dev, dtype=dt_)
    behind = torch.tensor([name.endswith("follower") for name in ob.NEIGHBOR_SLOTS], device=dev)
    contact = predicted_contact(gap, rel, present, behind, v, accel, times)  # (B, 4, 6, K)
    # Lateral admissibility.
    side_ok = {}
    for side, lat, exists in (("left", CHANGE_LEFT, "lane_left_exists"), ("right", CHANGE_RIGHT, "lane_right_exists")):
        slots = [_SLOT[f"{side}_lead"], _SLOT[f"{side}_follower"]]
        room = lane_change_safe(gap[:, slots], rel[:, slots], present[:, slots], cfg)
        side_ok[lat] = room & (ego[:, _EGO[exists]] > 0.5)
    direction, elapsed = state["direction"], state["elapsed"]
    active = direction != 0
    crossed = active & (lane == state["target"])
    # A running change towards an unsafe lane that the ego has not entered yet is aborted.
    toward = torch.where(direction > 0, side_ok[CHANGE_LEFT], side_ok[CHANGE_RIGHT])
    abort = active & ~crossed & ~toward
    direction = torch.where(abort, -direction, direction)
    elapsed = torch.where(abort, 0.0, elapsed)
    crossed = crossed | abort
    idle = ~active
    fast = v >= cfg.min_lane_change_speed
    lat_ok = torch.stack((idle, (idle & fast & side_ok[CHANGE_LEFT]) | (direction > 0),
                          (idle & fast & side_ok[CHANGE_RIGHT]) | (direction < 0)), dim=-1)  # (B, 3)
    # Which slots each lateral part watches, and when: (B, 3, 6, K).
    enter, leave = crossing_times(ego[:, _EGO["lane_width"]] * ob.LATERAL_SCALE, ego_width,
                                  options.lane_change_duration)
    t = times[None, :]
    all_t = torch.ones(B, len(times), dtype=torch.bool, device=dev)
    none_t = ~all_t
    until_left = t <= (leave - elapsed)[:, None]
    from_entered = t >= (enter - elapsed)[:, None]
    own_running = torch.where(crossed[:, None], all_t, until_left)
    run_left = (direction > 0) ^ crossed  # the running change's other lane is on the left
    toward_w = torch.where(crossed[:, None], until_left, from_entered)

    def windows(own: Tensor, left: Tensor, right: Tensor) -> Tensor:  # each (B, K) -> (B, 6, K)
        per = {"lead": own, "follower": own, "left_lead": left, "left_follower": left, "right_lead": right,
               "right_follower": right}
        return torch.stack([per[name] for name in ob.NEIGHBOR_SLOTS], dim=1)

    running = windows(own_running, torch.where(run_left[:, None], toward_w, none_t),
                      torch.where(run_left[:, None], none_t, toward_w))
    fresh_until, fresh_from = t <= leave[:, None], t >= enter[:, None]
    idle_w = torch.stack((windows(all_t, none_t, none_t), windows(fresh_until, fresh_from, none_t),
                          windows(fresh_until, none_t, fresh_from)), dim=1)  # (B, 3, 6, K)
    watch = torch.where(active[:, None, None, None], running[:, None], idle_w)
    hit = contact[:, None] & watch[:, :, None]  # (B, 3, 4, 6, K)
    first = torch.where(hit, times, torch.inf).amin(-1).amin(-1)  # (B, 3, 4)
    collision_time = first.reshape(B, NUM_OPTIONS)
    lat_mask = lat_ok[:, :, None].expand(B, 3, len(LONGITUDINAL)).reshape(B, NUM_OPTIONS)
    best = torch.where(lat_mask, collision_time, -torch.inf).amax(-1, keepdim=True)
    mask = lat_mask & (collision_time >= best)
    return dict(mask=mask, collision_time=collision_time, abort=abort)


def safest_allowed(option: Tensor, mask: Tensor) -> Tensor:
    """For each requested option ``(B,)``, itself if allowed, else the allowed option closest to it.

    Among allowed options (all equally safe by construction of the mask), the one with the
    same lateral part and the nearest longitudinal part wins; then the nearest longitudinal
    part of another lateral part, keep lane first.
    """
    n_lon = len(LONGITUDINAL)
    k = torch.arange(NUM_OPTIONS, device=option.device)
    lat, lon = option[:, None] // n_lon, option[:, None] % n_lon
    score = (k // n_lon == lat) * 100.0 - (k % n_lon - lon).abs() * 10.0 - (k // n_lon != KEEP_LANE) * 1.0
    best = torch.where(mask, score, -torch.inf).argmax(-1)
    ok = mask.gather(1, option[:, None].clamp(0, NUM_OPTIONS - 1))[:, 0] & (option >= 0) & (option < NUM_OPTIONS)
    return torch.where(ok, option, best)


class Shield(Transform):
    """Environment transform: writes ``"action_mask"`` ``(B, 12)`` bool and enforces it.

    Put it after :func:`~sadrl.modules.pilot.pilot_primer` on a
    :class:`~sadrl.envs.HighwayEnv`; the policy writes ``"option"`` and, through the
    :class:`~sadrl.modules.pilot.Pilot`, ``"action"`` and ``("next", "pilot")``. An option
    outside the mask that reaches the env is replaced by :func:`safest_allowed` and the pilot
    recomputes the control from it (where the policy did not run the pilot at all, the
    shield runs it for every sub-env, so that random options from the action spec drive
    properly). Each step's output carries ``"shield_intervened"``
    ``(B,)`` bool, ``"executed_option"`` ``(B,)`` long (what the pilot executed) and
    ``"shield_interventions"`` ``(B,)`` long (replacements so far in the episode).

    Args:
        pilot: the pilot that executes options (its lanes, time step and vehicle).
        sensor_range: the environment's sensor range [m].
        config: thresholds; ``ShieldConfig(enabled=False)`` switches the shield off.
        option_key: where the policy writes its option.
    """

    def __init__(self, pilot: Pilot, sensor_range: float, config: ShieldConfig | None = None,
                 option_key: str = "option"):
        super().__init__(in_keys=[], out_keys=["action_mask", "shield_intervened", "executed_option",
                                               "shield_interventions"])
        self.pilot, self.sensor_range = pilot, float(sensor_range)
        self.config = config or ShieldConfig()
        self.option_key = option_key

    @classmethod
    def for_env(cls, env, pilot: Pilot, config: ShieldConfig | None = None, option_key: str = "option") -> "Shield":
        """A shield for a :class:`~sadrl.envs.HighwayEnv` (or an env that wraps one)."""
        base = getattr(env, "base_env", env)
        return cls(pilot, base.config.sensor_range, config, option_key)

    # ----------------------------------------------------------- mask
    def _state(self, td: TensorDictBase) -> dict[str, Tensor]:
        if ("pilot", "direction") not in td.keys(True):
            raise KeyError("Shield: no ('pilot', ...) maneuver state in the tensordict; put pilot_primer(...) before "
                           "the shield on the env and the Pilot in the policy")
        return {k: td.get(("pilot", k)) for k in PILOT_STATE}

    def _write_mask(self, td: TensorDictBase) -> TensorDictBase:
        ego, nb = td.get(("observation", "ego")), td.get(("observation", "neighbors"))
        state = self._state(td)
        if not self.config.enabled:
            td.set("action_mask", torch.ones(*ego.shape[:-1], NUM_OPTIONS, dtype=torch.bool, device=ego.device))
            return td
        view = option_mask(ego, nb, state, self.pilot.num_lanes, self.sensor_range, self.config, self.pilot.options,
                           self.pilot.vehicle.width)
        if view["abort"].any():
            new = abort_lane_change(ego, state, self.pilot.num_lanes, view["abort"])
            for k in PILOT_STATE:
                td.set(("pilot", k), new[k])
        td.set("action_mask", view["mask"])
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        td = self._write_mask(tensordict_reset)
        B = td.batch_size
        td.set("shield_intervened", torch.zeros(B, dtype=torch.bool, device=td.device))
        td.set("executed_option", torch.zeros(B, dtype=torch.long, device=td.device))
        td.set("shield_interventions", torch.zeros(B, dtype=torch.long, device=td.device))
        return td

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        td = self._write_mask(next_tensordict)
        intervened = td.get("shield_intervened", None)
        if intervened is None:  # no option reached the env (e.g. a continuous policy)
            intervened = torch.zeros(td.batch_size, dtype=torch.bool, device=td.device)
            td.set("shield_intervened", intervened)
            td.set("executed_option", torch.zeros(td.batch_size, dtype=torch.long, device=td.device))
        count = tensordict.get("shield_interventions", None)
        count = torch.zeros_like(intervened, dtype=torch.long) if count is None else count
        td.set("shield_interventions", count + intervened.long())
        return td

    # ----------------------------------------------------- enforcement
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        option = tensordict.get(self.option_key, None)
        if option is None:
            return tensordict
        option = option.reshape(tensordict.batch_size)
        mask = tensordict.get("action_mask", None)
        if mask is None or not self.config.enabled:
            executed, intervened = option, torch.zeros_like(option, dtype=torch.bool)
        else:
            executed = safest_allowed(option, mask)
            intervened = executed != option
        piloted = ("next", "pilot", "direction") in tensordict.keys(True)
        if not piloted:
            # The policy did not run the pilot (e.g. random options from the action spec):
            # execute every option here.
            control, new = self.pilot_control(tensordict, executed)
            tensordict.set("action", control)
            for k in PILOT_STATE:
                tensordict.set(("next", "pilot", k), new[k])
        elif intervened.any():
            control, new = self.pilot_control(tensordict, executed)
            tensordict.set("action", torch.where(intervened[:, None], control, tensordict.get("action")))
            for k in PILOT_STATE:
                old = tensordict.get(("next", "pilot", k))
                tensordict.set(("next", "pilot", k), torch.where(intervened, new[k], old))
        tensordict.set(("next", "shield_intervened"), intervened)
        tensordict.set(("next", "executed_option"), executed)
        return tensordict

    def pilot_control(self, tensordict: TensorDictBase, option: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """The pilot's control and next state for ``option`` from the state in ``tensordict``."""
        p = self.pilot
        return pilot_step(option, tensordict.get(("observation", "ego")), p.read_state(tensordict), p.num_lanes, p.dt,
                          p.vehicle, p.options)

    # ------------------------------------------------------------ specs
    def transform_input_spec(self, input_spec):
        # The option is an action of the hierarchical env next to the control.
        actions = input_spec["full_action_spec"]
        actions[self.option_key] = Categorical(NUM_OPTIONS, shape=actions.shape, dtype=torch.long,
                                               device=actions.device)
        return input_spec

    def transform_observation_spec(self, observation_spec):
        B, dev = observation_spec.shape, observation_spec.device
        observation_spec["action_mask"] = Categorical(2, shape=(*B, NUM_OPTIONS), dtype=torch.bool, device=dev)
        observation_spec["shield_intervened"] = Categorical(2, shape=B, dtype=torch.bool, device=dev)
        observation_spec["executed_option"] = Categorical(NUM_OPTIONS, shape=B, dtype=torch.long, device=dev)
        observation_spec["shield_interventions"] = Unbounded(shape=B, dtype=torch.long, device=dev)
        return observation_spec
