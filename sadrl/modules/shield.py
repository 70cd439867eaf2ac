"""The shield: which options are safe now, as an ``action_mask``, and its enforcement.

Lateral rules: no lane change towards a lane that does not exist, below
``min_lane_change_speed``, or where the gap ahead or behind in the target lane is shorter
than ``min_gap`` or closes within ``min_ttc`` seconds. A running lane change is committed:
only options that continue it are allowed; before the ego has crossed into the target lane,
a change whose target gap has become unsafe is aborted (the pilot returns to the lane it left).

Longitudinal rule: each option's short-horizon prediction (the ego with the option's
acceleration, the others at constant speed, along the road) is checked against the vehicles
of the lanes the ego occupies while the option runs (a lane change: the own lane until the
ego's body has left it, the target lane from when it enters; at low speed the pilot's profile
slows down, see :func:`~sadrl.modules.pilot.lane_change_rate`, and the own lane is watched
until the profile at the slowest speed of the prediction has left it); an option that
collides is masked wherever another allowed option does not (where every option collides,
those that collide latest stay allowed). Following distance (``lead_decel``, after RSS): an
option is also unsafe where, once it has run for ``reaction_time``, braking as hard as the
hardest option could not stop the ego ``min_gap`` behind the lead of the lane it drives in,
should the lead brake at ``lead_decel``: the prediction above assumes constant speeds, and a lead
that brakes, or cuts out to reveal a slower vehicle, needs that margin. With
``stop_within_sight`` a lane with no lead in view is held to the same rule against a stopped
vehicle at the end of the sensor range. Speed (``max_speed``, off by default): no accelerating
at or above it. Cut-ins (``cut_in_horizon``, off by default): a lead beside that moves into the
ego's lane counts as its lead before its centre crosses the lane line. Returns (``return_hold``,
off by default): no change back towards the lane just left for a while after a change ends,
where the other options are as safe.

Pure functions of the observation (read through :func:`~sadrl.envs.observation.decode_ego` and
:func:`~sadrl.envs.observation.decode_neighbors`) compute the mask (:func:`option_mask`), with the
times to collision of :mod:`sadrl.envs.metrics`;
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

from sadrl.compiling import compile_core
from sadrl.envs import observation as ob
from sadrl.envs.dynamics import VEHICLE_TYPE_2
from sadrl.envs.metrics import first_contact_batch_last
from sadrl.modules.following import following_times
from sadrl.modules.lanes import crossing_times, lane_change_safe, watched_neighbors
from sadrl.modules.options import CHANGE_LEFT, CHANGE_RIGHT, KEEP_LANE, LONGITUDINAL, NUM_OPTIONS, OptionConfig
from sadrl.modules.pilot import PILOT_STATE, Pilot, abort_lane_change, lane_change_rate

__all__ = ["ShieldConfig", "crossing_times", "lane_change_safe", "option_mask", "safest_allowed", "watched_neighbors",
           "Shield"]


@dataclass(frozen=True)
class ShieldConfig:
    """Thresholds of the shield.

    Attributes:
        min_gap: shortest bumper-to-bumper gap to the target lane's lead and follower for a
            lane change [m].
        min_ttc: shortest time to collision with them (at the current speeds) [s].
        min_lane_change_speed: no lane change starts below this speed [m/s].
        horizon: length of the longitudinal prediction [s].
        enabled: if False the mask allows every option and nothing is replaced (the pilot
            still never starts a change towards a missing lane).
        lead_decel: if positive, the following-distance rule: an option is unsafe where,
            after it runs for ``reaction_time``, the ego braking as hard as the hardest
            longitudinal part could not stop ``min_gap`` behind the lead of the lane it drives
            in, should the lead brake at this deceleration [m/s^2] (RSS's longitudinal rule; the
            default, 8, is the hard-brake option's). 0: off.
        reaction_time: the time an option runs before the ego could brake [s].
        stop_within_sight: with the following-distance rule, a lane without a lead in view
            counts as if a stopped vehicle stood at the end of the sensor range in it: the ego
            must always be able to stop within what it sees (the assured clear distance ahead),
            which caps its speed (about 38 m/s at the defaults: 100 m of view, 8 m/s^2, 5 m).
            Off by default.
        max_speed: if positive, the accelerating longitudinal part is masked at or above this
            speed [m/s] (e.g. 36.1, the 130 km/h of UN R157's lane-keeping systems); 0: no limit.
        cut_in_horizon: if positive, a lead of a lane beside whose body reaches into the ego's
            lane within this many seconds (at its observed lateral speed, with
            ``HighwayConfig.neighbor_motion``; where it is now without) is also watched as the own
            lane's lead (:func:`watched_neighbors`) [s]. 0: the own lane's lead is the vehicle
            whose centre is in it.
        return_hold: if positive, for this many seconds after a lane change has ended no change
            back towards the lane it left may start, unless every other option is predicted to meet
            a vehicle (or to break the following distance) sooner than that change would [s]. 0: off.
    """

    min_gap: float = 5.0
    min_ttc: float = 3.0
    min_lane_change_speed: float = 8.0
    horizon: float = 3.0
    enabled: bool = True
    lead_decel: float = 8.0
    reaction_time: float = 0.1
    stop_within_sight: bool = False
    max_speed: float = 0.0
    cut_in_horizon: float = 0.0
    return_hold: float = 0.0

    def __post_init__(self):
        for name in ("min_gap", "min_ttc", "horizon"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ShieldConfig.{name} must be positive, got {getattr(self, name)}")
        for name in ("lead_decel", "reaction_time", "max_speed", "cut_in_horizon", "return_hold"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ShieldConfig.{name} must be >= 0, got {getattr(self, name)}")


def option_mask(ego: Tensor, neighbors: Tensor, state: dict[str, Tensor], num_lanes: int, sensor_range: float,
                cfg: ShieldConfig = ShieldConfig(), options: OptionConfig = OptionConfig(),
                ego_width: float = VEHICLE_TYPE_2.width, core=None, motion: Tensor | None = None) -> dict[str, Tensor]:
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
        core: the numerical core to run (:func:`_option_mask_core`, or a compiled copy).
        motion: ``(B, 6, 2)`` ``("observation", "neighbor_motion")`` where the env observes it
            (read by ``cfg.cut_in_horizon``).

    Returns:
        ``mask`` ``(B, 12)`` bool (at least one option allowed), ``collision_time`` ``(B, 12)``
        predicted first contact [s] (``inf``: none within the horizon), ``abort`` ``(B,)``
        bool: running lane changes to abort.
    """
    core = core or _option_mask_core
    neighbors = watched_neighbors(ego, neighbors, motion, cfg.cut_in_horizon) if cfg.cut_in_horizon > 0 else neighbors
    mask, collision_time, abort = core(ego, neighbors, state["direction"].to(ego.dtype), state["target"].to(ego.dtype),
                                       state["elapsed"].to(ego.dtype), state["last"].to(ego.dtype),
                                       state["since"].to(ego.dtype), num_lanes, sensor_range, cfg, options, ego_width)
    return dict(mask=mask > 0.5, collision_time=collision_time, abort=abort > 0.5)


def _option_mask_core(ego: Tensor, neighbors: Tensor, direction: Tensor, target: Tensor, elapsed: Tensor,
                      last: Tensor, since: Tensor, num_lanes: int, sensor_range: float, cfg: ShieldConfig, options: OptionConfig,
                      ego_width: float) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`option_mask` with float inputs and outputs (1.0 = True), computed with the batch last.

    Compiled CPU code is fast with float outputs and with the batch as the innermost dim.
    """
    dev, dt_ = ego.device, ego.dtype
    n_lon = len(LONGITUDINAL)
    e = ob.decode_ego(ego, num_lanes)  # fields (B,)
    nb = ob.decode_neighbors(neighbors, sensor_range)
    v, lane = e.speed, e.lane_index
    gap, rel, present = nb.gap.t(), nb.relative_speed.t(), nb.present.t()  # (6, B)
    accel = torch.tensor(options.accelerations, device=dev, dtype=dt_)
    behind = torch.tensor([name.endswith("follower") for name in ob.NEIGHBOR_SLOTS], device=dev)
    # Lateral admissibility: room in the lane beside (lead and follower, in slot order).
    side_ok = {}
    for slot, lat, exists in (("left_lead", CHANGE_LEFT, e.lane_left_exists),
                              ("right_lead", CHANGE_RIGHT, e.lane_right_exists)):
        k = ob.SLOT_INDEX[slot]  # the lead, then the follower of that lane
        room = lane_change_safe(nb.gap[:, k:k + 2], nb.relative_speed[:, k:k + 2], nb.present[:, k:k + 2], cfg)
        side_ok[lat] = room & exists
    active = direction != 0
    crossed = active & (lane == target)
    # A running change towards an unsafe lane that the ego has not entered yet is aborted.
    toward = torch.where(direction > 0, side_ok[CHANGE_LEFT], side_ok[CHANGE_RIGHT])
    abort = active & ~crossed & ~toward
    direction = torch.where(abort, -direction, direction)
    elapsed = torch.where(abort, 0.0, elapsed)
    crossed = crossed | abort
    idle = ~active
    fast = v >= cfg.min_lane_change_speed
    lat_ok = (idle, (idle & fast & side_ok[CHANGE_LEFT]) | (direction > 0),
              (idle & fast & side_ok[CHANGE_RIGHT]) | (direction < 0))
    # When each option meets each vehicle it watches. First contacts over the whole horizon
    # give those within "until u" windows; "from l" windows (the target lane, from when the
    # body enters it) need a second pass.
    enter, leave = crossing_times(e.lane_width, ego_width, options.lane_change_duration)
    # The profile runs slower at low speed (never faster than in time): the body enters the
    # target lane no earlier than the profile's time says, and leaves its own lane no later
    # than at the rate of the slowest speed in the horizon (per longitudinal part).
    slowest = torch.where(accel[:, None] < 0, (v + accel[:, None] * cfg.horizon).clamp_min(0.0), v)  # (4, B)
    slowest_rate = lane_change_rate(slowest, options)[0].clamp_min(1e-6)
    until_t = torch.where(active, leave - elapsed, leave) / slowest_rate  # (4, B)
    # Once crossed, a body that is already out of the lane it came from stays out.
    d = e.lateral_offset
    out = crossed & (torch.where(direction > 0, -d, d) + 0.5 * ego_width <= 0.5 * e.lane_width)
    until_t = torch.where(out, 0.0, until_t)[:, None]  # (4, 1, B)
    from_t = torch.where(active, enter - elapsed, enter).clamp_min(0.0)
    zero = torch.zeros((), dtype=dt_, device=dev)
    first_all = first_contact_batch_last(gap, rel, present, behind, v, accel, zero, cfg.horizon)  # (4, 6, B)
    first_from = first_contact_batch_last(gap, rel, present, behind, v, accel, from_t, cfg.horizon)
    first_until = torch.where(first_all <= until_t, first_all, torch.inf)
    # Slots in NEIGHBOR_SLOTS order: left lead, left follower, lead, follower, right lead, right follower.
    pair = lambda f, k: torch.minimum(f[:, 2 * k], f[:, 2 * k + 1])  # noqa: E731  (4, 6, B) -> (4, B) of lane k
    own_all, own_until = pair(first_all, 1), pair(first_until, 1)
    left_from, right_from = pair(first_from, 0), pair(first_from, 2)
    left_until, right_until = pair(first_until, 0), pair(first_until, 2)
    # Idle: keep lane watches the own lane; a change the own lane until the body has left it
    # and the target lane from when it enters. Running: before crossing like a fresh change
    # (shifted by the time elapsed); after it, the own (target) lane, and the lane it came
    # from until the body has left it.
    run_left = (direction > 0) ^ crossed
    before = torch.minimum(own_until, torch.where(run_left, left_from, right_from))
    after = torch.minimum(own_all, torch.where(run_left, left_until, right_until))
    running = torch.where(crossed, after, before)  # (4, B)
    idle_times = (own_all, torch.minimum(own_until, left_from), torch.minimum(own_until, right_from))
    rows = [torch.where(active, running, t_lat) for t_lat in idle_times]  # 3 x (4, B)
    collision_time = torch.cat(rows, dim=0)  # (12, B), option order
    if cfg.lead_decel > 0:
        collision_time = torch.minimum(collision_time, following_times(v, gap, rel, present, accel, cfg, direction,
                                                                             active & ~crossed, -min(options.accelerations),
                                                                             sensor_range if cfg.stop_within_sight else None))
    if cfg.max_speed > 0:  # accelerating at or above the limit counts as sooner than any collision
        over = (accel[:, None] > 0) & (v >= cfg.max_speed)  # (4, B)
        collision_time = torch.where(over.repeat(len(lat_ok), 1), -1.0, collision_time)
    def latest(lat_ok):  # the lateral mask (12, B) and the latest first contact among its options (B,)
        lat_mask = torch.cat([ok.expand(n_lon, -1) for ok in lat_ok], dim=0)
        masked = torch.where(lat_mask, collision_time, -torch.inf)
        best = masked[0]
        for k in range(1, NUM_OPTIONS):  # a max over 12 rows; small reductions compile slowly on CPU
            best = torch.maximum(best, masked[k])
        return lat_mask, best

    lat_mask, best = latest(lat_ok)
    if cfg.return_hold > 0:  # no change back towards the lane just left, where that costs no safety
        recent = idle & (since < cfg.return_hold - 1e-4)
        held_mask, held_best = latest((lat_ok[0], lat_ok[1] & ~(recent & (last < 0)), lat_ok[2] & ~(recent & (last > 0))))
        keep = held_best >= best
        lat_mask, best = torch.where(keep, held_mask, lat_mask), torch.where(keep, held_best, best)
    mask = lat_mask & (collision_time >= best)
    return mask.to(dt_).t(), collision_time.t(), abort.to(dt_)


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
        compile: run the mask's numerical core through ``torch.compile``.
    """

    def __init__(self, pilot: Pilot, sensor_range: float, config: ShieldConfig | None = None,
                 option_key: str = "option", compile: bool = False):
        super().__init__(in_keys=[], out_keys=["action_mask", "shield_intervened", "executed_option",
                                               "shield_interventions"])
        self.pilot, self.sensor_range = pilot, float(sensor_range)
        self.config = config or ShieldConfig()
        self.option_key = option_key
        self._core = compile_core(_option_mask_core) if compile else _option_mask_core

    @classmethod
    def for_env(cls, env, pilot: Pilot, config: ShieldConfig | None = None, option_key: str = "option") -> "Shield":
        """A shield for a :class:`~sadrl.envs.HighwayEnv` (or an env that wraps one); compiled if the env is."""
        base = getattr(env, "base_env", env)
        return cls(pilot, base.config.sensor_range, config, option_key, compile=base.config.compile)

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
                           self.pilot.vehicle.width, core=self._core, motion=td.get(("observation", "neighbor_motion"), None))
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
            inside = (option >= 0) & (option < NUM_OPTIONS)
            allowed = mask.gather(-1, option.clamp(0, NUM_OPTIONS - 1)[..., None])[..., 0] & inside
            if bool(allowed.all()):  # the usual case with a masked policy: nothing to replace
                executed, intervened = option, torch.zeros_like(allowed)
            else:
                executed = safest_allowed(option, mask)
                intervened = executed != option
        piloted = ("next", "pilot", "direction") in tensordict.keys(True)
        if not piloted:
            # The policy did not run the pilot (e.g. random options from the action spec):
            # execute every option here.
            control, new = self.pilot.control(tensordict, executed)
            tensordict.set("action", control)
            for k in PILOT_STATE:
                tensordict.set(("next", "pilot", k), new[k])
        elif intervened.any():
            control, new = self.pilot.control(tensordict, executed)
            tensordict.set("action", torch.where(intervened[:, None], control, tensordict.get("action")))
            for k in PILOT_STATE:
                old = tensordict.get(("next", "pilot", k))
                tensordict.set(("next", "pilot", k), torch.where(intervened, new[k], old))
        tensordict.set(("next", "shield_intervened"), intervened)
        tensordict.set(("next", "executed_option"), executed)
        return tensordict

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
