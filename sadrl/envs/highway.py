"""The batched highway simulator as a TorchRL :class:`~torchrl.envs.EnvBase`.

``B`` independent sub-environments step together as tensors. The changing state travels in
the tensordict under ``"state"``; the scenario bank and the tensors derived from it are the
environment's fixed parameters. Each sub-env draws its scenario at reset from its own
counter-based random stream, so a batch of ``B`` with seed ``k`` behaves exactly like ``B``
single environments with seeds ``k, k + 1, ..., k + B - 1``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from sadrl.compiling import compile_core
from sadrl.envs import observation as ob
from sadrl.envs.bank import ScenarioBank
from sadrl.envs.config import HighwayConfig
from sadrl.envs.draws import scenario_draw
from sadrl.envs.dynamics import rk4_step
from sadrl.envs.geometry import wrap_angle
from sadrl.envs.metrics import Termination, collides, offroad, termination_code, termination_reward
from sadrl.envs.render import FrameStyle, StateRenderer
from sadrl.envs.road import (
    bank_road, cached_lane_coordinates, offsets_on_lanes, project_onto_lanes, project_points, tracking_window,
)
from sadrl.envs.state import EgoState, HighwayState
from sadrl.envs import reactive as rx
from sadrl.envs.traffic import cached_traffic_index, collision_candidates, lane_neighbors, recorded_motion

__all__ = ["HighwayEnv"]


class HighwayEnv(EnvBase):
    """Highway driving in recorded or synthetic scenarios; the ego follows the KS model.

    Args:
        bank: the scenarios (validated here).
        batch_size: number of sub-environments ``B``.
        config: environment settings.
        device: where the simulation runs; the bank is moved there.
        seed: seed of the sub-environments' scenario draws (sub-env ``i`` uses ``seed + i``).

    Keys of a step's output (all with leading batch dim ``B``):
        ``("observation", "ego")`` ``(12,)``, ``("observation", "neighbors")`` ``(6, 4)``,
        ``("observation", "goal")`` ``(2,)``: see :mod:`sadrl.envs.observation`; with
        ``config.neighbor_motion`` also ``("observation", "neighbor_motion")`` ``(6, 2)``.
        ``"termination"``: long :class:`~sadrl.envs.metrics.Termination` code (0 while running).
        ``("state", ...)``: the simulator state, :class:`~sadrl.envs.state.HighwayState`'s fields
        (``("state", "ego", "x")`` ... ``("state", "ego", "yaw")``: the ego's KS state;
        ``("state", "t")``, ``("state", "scenario")``, ...).
        ``"reward"``, ``"done"``, ``"terminated"``, ``"truncated"``: ``(1,)`` each. A time-out
        past the goal's time interval terminates; a time-out at the scenario's horizon with
        time left in the goal interval truncates.

    Action:
        ``"action"`` ``(2,)``: ``[steering velocity [rad/s], acceleration [m/s^2]]`` bounded by
        the vehicle's limits. Values beyond the bounds are clipped; NaN raises (or becomes 0,
        see :class:`~sadrl.envs.config.HighwayConfig`).

    Examples:
        >>> from sadrl.scenarios.builders import random_traffic_bank
        >>> env = HighwayEnv(random_traffic_bank(8), batch_size=4, seed=0)
        >>> env.rollout(5)["next", "termination"].shape
        torch.Size([4, 5])
    """

    def __init__(
        self,
        bank: ScenarioBank,
        batch_size: int = 1,
        config: HighwayConfig | None = None,
        device: torch.device | str | None = None,
        seed: int = 0,
    ):
        super().__init__(device=device, batch_size=torch.Size([batch_size]))
        self.config = config or HighwayConfig()
        self.bank = bank.validate().to(self.device)
        #: The entries under ``"observation"``, in the order they are documented above.
        self.observation_entries = ("ego", "neighbors", "goal") + (
            ("neighbor_motion",) if self.config.neighbor_motion else ())
        self._prepare(self.bank)
        self._make_specs()
        self._fixed: Tensor | None = None
        #: Where resets get their scenarios instead (``source.draw(env, which)`` refills the bank's
        #: rows and returns them; e.g. :class:`sadrl.scenarios.stream.ScenarioStream`); None: the bank.
        self.source = None
        self._seeds = torch.zeros(batch_size, dtype=torch.long, device=self.device)
        self._episodes = torch.zeros(batch_size, dtype=torch.long, device=self.device)
        self.set_seed(seed)
        # realize_reads_threshold=1 keeps intermediate results that are read more than once
        # instead of recomputing them in every consumer: about 1.5x faster on CPU (with vectorised loops).
        self._core = compile_core(self._advance, vectorize=False, realize_reads_threshold=1) if self.config.compile else self._advance

    # ------------------------------------------------------------------ set-up
    def _prepare(self, bank: ScenarioBank) -> None:
        """Tensors derived once from the bank: flat lanes, other vehicles' lane coordinates."""
        S, _, T = bank.veh_x.shape
        self._road = bank_road(bank)
        scen = torch.arange(S, device=self.device)
        # Other vehicles in lane coordinates and orderings along the road, computed once:
        # they replay their recordings.
        veh_s, veh_d, veh_lane = cached_lane_coordinates(self._road, bank, tracking_window(self._road, bank))
        vp = self.config.vehicle
        self._traffic = cached_traffic_index(
            bank.veh_x, bank.veh_y, bank.veh_yaw, bank.veh_v, bank.veh_valid, bank.veh_length, bank.veh_width,
            veh_s, veh_d, veh_lane, num_lanes=bank.num_lanes, ego_radius=0.5 * math.hypot(vp.length, vp.width))
        self._T = T
        # Segments examined each step around the last step's segment: enough for one step
        # of travel at top speed.
        travel = self.config.vehicle.v_max * float(bank.dt.max())
        seg_len = max(self._road.min_segment_length(), 1e-3)
        k_c = math.ceil(travel / seg_len)
        self._window_centre = torch.arange(-k_c, k_c + 1, device=self.device)
        self._lane_length = self._road.lane_length()
        hl, hw = 0.5 * self.config.vehicle.length, 0.5 * self.config.vehicle.width
        self._corner_along = torch.tensor([hl, -hl, -hl, hl], device=self.device)
        self._corner_across = torch.tensor([hw, hw, -hw, -hw], device=self.device)
        w = self.config.reward
        self._weights = torch.tensor(
            [0.0, w.goal_reached, w.collision, w.timeout, w.standstill, w.offroad], device=self.device)
        self._ego0, self._hint0, self._obs0 = self._starts(scen)

    def _starts(self, scen: Tensor) -> tuple[EgoState, Tensor, dict[str, Tensor]]:
        """The KS start state (fields ``(len(scen),)``), lane hints and step-0 observation of scenarios ``scen``.

        A reset only gathers these: the observation at step 0 depends on the scenario alone.
        """
        b, bank = self.config.vehicle.b, self.bank
        cx, cy, yaw = bank.ego_x[scen], bank.ego_y[scen], bank.ego_yaw[scen]  # the box centre -> the rear axle
        hint0 = project_points(self._road, scen, cx[:, None], cy[:, None]).segment[:, 0]  # (len(scen), L)
        ego0 = EgoState(*(f.to(torch.float32) for f in (
            cx - b * torch.cos(yaw), cy - b * torch.sin(yaw), torch.zeros_like(cx), bank.ego_v[scen], yaw)))
        ev = self._evaluate(scen, torch.zeros_like(scen), ego0, torch.zeros_like(ego0.v), hint0, self._window_centre)
        return ego0, hint0, {k: ev[k] for k in (*self.observation_entries, "hint", "s")}

    def _make_specs(self) -> None:
        B, L = self.batch_size, self.bank.num_lanes
        vp = self.config.vehicle
        f32 = dict(dtype=torch.float32, device=self.device)
        state = Composite(
            ego=Composite({k: Unbounded(shape=B, **f32) for k in EgoState._fields}, shape=B, device=self.device),
            accel=Unbounded(shape=B, **f32),
            still=Unbounded(shape=B, **f32),
            s=Unbounded(shape=B, **f32),
            t=Unbounded(shape=B, dtype=torch.long, device=self.device),
            scenario=Unbounded(shape=B, dtype=torch.long, device=self.device),
            hint=Unbounded(shape=(*B, L), dtype=torch.long, device=self.device),
            **({"reactive": rx.slots_spec(B, R, self.device)} if (R := self.config.reactive.vehicles) else {}),
            shape=B, device=self.device,
        )
        self.observation_spec = Composite(
            observation=Composite(
                ego=Unbounded(shape=(*B, len(ob.EGO_FEATURES)), **f32),
                neighbors=Unbounded(shape=(*B, len(ob.NEIGHBOR_SLOTS), len(ob.NEIGHBOR_FEATURES)), **f32),
                goal=Unbounded(shape=(*B, len(ob.GOAL_FEATURES)), **f32),
                **({"neighbor_motion": Unbounded(
                    shape=(*B, len(ob.NEIGHBOR_SLOTS), len(ob.NEIGHBOR_MOTION_FEATURES)), **f32)}
                   if self.config.neighbor_motion else {}),
                shape=B, device=self.device,
            ),
            termination=Categorical(len(Termination), shape=B, dtype=torch.long, device=self.device),
            state=state,
            shape=B, device=self.device,
        )
        self.state_spec = Composite(state=state.clone(), shape=B, device=self.device)
        self.action_spec = Bounded(
            low=torch.tensor([vp.steer_rate_min, -vp.a_max], **f32).expand(*B, 2),
            high=torch.tensor([vp.steer_rate_max, vp.a_max], **f32).expand(*B, 2),
            shape=(*B, 2), **f32,
        )
        self.reward_spec = Unbounded(shape=(*B, 1), **f32)
        flag = dict(n=2, shape=(*B, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(
            done=Categorical(**flag), terminated=Categorical(**flag), truncated=Categorical(**flag),
            shape=B, device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self._seeds = seed + torch.arange(self.batch_size[0], device=self.device)
        self._episodes.zero_()

    def stream_state(self) -> dict[str, Tensor]:
        """Where the sub-envs' scenario streams are (their seeds and episode counters), to save."""
        source = {} if self.source is None else {"source": self.source.state_dict()}
        return {"seeds": self._seeds.clone(), "episodes": self._episodes.clone(), **source}

    def load_stream_state(self, state: dict[str, Tensor]) -> None:
        """Continue the streams where :meth:`stream_state` left them."""
        if state["seeds"].shape != self._seeds.shape:
            raise ValueError(f"stream state of {state['seeds'].shape[0]} sub-envs, this env has {self.batch_size[0]}")
        self._seeds = state["seeds"].to(self.device).clone()
        self._episodes = state["episodes"].to(self.device).clone()
        if self.source is not None and "source" in state:
            self.source.load_state_dict(state["source"], self)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Close the env and its scenario source (a collector's ``shutdown`` closes its env)."""
        if self.source is not None:
            self.source.close()
        super().close(raise_if_closed=raise_if_closed)

    # -------------------------------------------------------------- scenarios
    def fix_scenarios(self, scenarios: Tensor | list[int] | None) -> None:
        """Make sub-env ``i`` play scenario ``scenarios[i]`` at every reset (``None``: draw again)."""
        if scenarios is None:
            self._fixed = None
            return
        idx = torch.as_tensor(scenarios, dtype=torch.long, device=self.device)
        S = self.bank.batch_size[0]
        if idx.shape != self.batch_size or (idx < 0).any() or (idx >= S).any():
            raise ValueError(f"fix_scenarios: need {self.batch_size[0]} indices in [0, {S}), got {idx.tolist()}")
        self._fixed = idx

    def _draw(self, which: Tensor) -> Tensor:
        """Scenario for each sub-env in ``which`` (long indices); advances their streams."""
        if self._fixed is not None:
            return self._fixed[which]
        if self.source is not None:
            return self.source.draw(self, which)
        drawn = scenario_draw(self._seeds[which], self._episodes[which], self.bank.batch_size[0])
        self._episodes[which] += 1
        return drawn

    def render(self, tensordict: TensorDictBase, index: int | None = 0, text: str = "",
               style: FrameStyle | None = None) -> np.ndarray:
        """The ``(H, W, 3)`` uint8 frame of sub-env ``index``'s state in ``tensordict`` (its ``"state"`` entry);
        ``index=None``: all of them, ``(B, H, W, 3)``. The env keeps no state, so the caller passes it
        (TorchRL's ``PixelRenderTransform(pass_tensordict=True)`` does)."""
        if getattr(self, "_renderer", None) is None or (style is not None and style != self._renderer.style):
            self._renderer = StateRenderer(self.bank, self.config, style)
        state, rows = tensordict["state"], range(self.batch_size[0]) if index is None else [index]
        frames = [self._renderer.frame(state, i, text, moved=self.moved_vehicles(state, i)) for i in rows]
        return np.stack(frames) if index is None else frames[0]

    def moved_vehicles(self, state: TensorDictBase, i: int) -> dict[int, tuple[float, float, float]]:
        """``{vehicle: (x, y, yaw)}``: the reactive vehicles of sub-env ``i`` in an env ``state`` (empty if none)."""
        return rx.moved_poses(self._traffic, state, i)

    # ------------------------------------------------------------- simulation
    def _evaluate(self, scen: Tensor, t: Tensor, ego: EgoState, accel: Tensor, hint: Tensor,
                  window: Tensor, reactive: rx.ReactiveState | None = None) -> dict[str, Tensor]:
        """Observation and events of the ego in state ``ego`` at step ``t``; all inputs ``(B, ...)``.

        ``accel`` ``(B,)`` is the last step's realised acceleration [m/s^2]; ``hint`` ``(B, L)``
        holds a segment of each lane near the ego; ``window`` the offsets around it to search
        for the centre's closest segment; ``reactive`` the last step's reactive slots (or None).
        """
        vp, bank, L = self.config.vehicle, self.bank, self.bank.num_lanes
        psi, v = ego.yaw, ego.v
        cos, sin = torch.cos(psi), torch.sin(psi)
        cx, cy = ego.x + vp.b * cos, ego.y + vp.b * sin
        centre = project_onto_lanes(self._road, scen, cx[:, None], cy[:, None], (hint[:, :, None] + window)[:, None])
        # Corners relative to the centre, (B, 4) each.
        ox = self._corner_along * cos[:, None] - self._corner_across * sin[:, None]
        oy = self._corner_along * sin[:, None] + self._corner_across * cos[:, None]
        corner_on_lane = offsets_on_lanes(centre, self._lane_length[scen], ox, oy)
        c_ext, c_d, c_hw = centre.in_extent[:, 0], centre.d[:, 0], centre.half_width[:, 0]  # (B, L)
        lane = torch.where(c_ext, c_d.abs(), torch.inf).argmin(-1)  # (B,)
        ref = bank.ref_lane[scen][:, None]
        ego_s, ego_d = centre.s[:, 0].gather(1, ref)[:, 0], c_d.gather(1, ref)[:, 0]
        lanes = torch.arange(L, device=v.device)
        exists = c_ext.float()
        left = exists.gather(1, (lane - 1).clamp_min(0)[:, None])[:, 0] * (lane > 0)
        right = exists.gather(1, (lane + 1).clamp_max(L - 1)[:, None])[:, 0] * (lane < L - 1)
        d_lane = c_d.gather(1, lane[:, None])[:, 0]
        hw_lane = c_hw.gather(1, lane[:, None])[:, 0]
        head_err = wrap_angle(psi - centre.heading[:, 0].gather(1, lane[:, None])[:, 0])
        curv_lane = centre.curvature[:, 0].gather(1, lane[:, None])[:, 0]
        big = torch.full_like(c_d, L + 1.0)
        lm = torch.where(c_ext, lanes.float(), big).argmin(-1, keepdim=True)  # leftmost lane here
        rm = torch.where(c_ext, lanes.float(), -big).argmax(-1, keepdim=True)  # rightmost lane here
        left_edge = (c_hw.gather(1, lm) - c_d.gather(1, lm))[:, 0]
        right_edge = (c_hw.gather(1, rm) + c_d.gather(1, rm))[:, 0]
        # Other vehicles at step t: the few that may touch the ego, and the lane neighbours.
        step_row = scen * self._T + t.clamp_max(self._T - 1)  # stepping past the end repeats the last step
        if reactive is None:
            cand = collision_candidates(self._traffic, step_row, ego_s)  # fields (B, 2K)
            nb_veh, nb_present, nb_id = lane_neighbors(self._traffic, step_row, ego_s, lane, return_ids=True)
        else:  # reactive followers drive on from their last state, and more may switch
            cand, nb_veh, nb_present, reactive = rx.traffic_step(
                reactive, self._traffic, scen, t, step_row, ego_s, ego_d, v, lane, bank.dt[scen], vp.length,
                vp.width, self.config.reactive)
        box = (cx[:, None], cy[:, None], cos[:, None], sin[:, None], 0.5 * vp.length, 0.5 * vp.width)
        hit = collides(box, (cand.x, cand.y, cand.cos_yaw, cand.sin_yaw, 0.5 * cand.length, 0.5 * cand.width),
                       cand.valid)
        nb = ob.neighbor_features(nb_veh, nb_present, ego_s, ego_d, v, vp.length, self.config.sensor_range)
        motion = {}
        if self.config.neighbor_motion:  # open-loop replay only (HighwayConfig checks)
            motion["neighbor_motion"] = ob.neighbor_motion_features(
                *recorded_motion(self._traffic, scen, t, nb_id, bank.dt[scen]), nb)
        # Goal.
        time = t.to(v.dtype) * bank.dt[scen]
        g_s, g_t, g_v = bank.goal_s[scen], bank.goal_time[scen], bank.goal_speed[scen]
        in_goal = (
            (ego_s >= g_s[:, 0]) & (ego_s <= g_s[:, 1]) & (time >= g_t[:, 0]) & (time <= g_t[:, 1])
            & (v >= g_v[:, 0]) & (v <= g_v[:, 1])
            & bank.goal_lanes[scen].gather(1, lane[:, None])[:, 0] & centre.on_lane[:, 0].gather(1, lane[:, None])[:, 0]
        )
        to_goal = torch.where(torch.isfinite(g_s[:, 0]), (g_s[:, 0] - ego_s).clamp_min(0), 0.0)
        end = torch.minimum(g_t[:, 1], bank.horizon[scen].to(v.dtype) * bank.dt[scen])
        ego_obs = ob.encode_ego(ob.EgoReading(
            speed=v, acceleration=accel, steering_angle=ego.steer, lane_index=lane, lane_left_exists=left,
            lane_right_exists=right, lateral_offset=d_lane, heading_error=head_err, left_edge_distance=left_edge,
            right_edge_distance=right_edge, lane_width=2.0 * hw_lane, lane_curvature=curv_lane), L)
        goal_obs = torch.stack((to_goal / ob.GOAL_DISTANCE_SCALE, (end - time) / ob.TIME_SCALE), dim=-1)
        return dict(ego=ego_obs, neighbors=nb, goal=goal_obs, hint=centre.segment[:, 0], s=ego_s, collision=hit,
                    offroad=offroad(corner_on_lane), in_goal=in_goal, centre_error=d_lane.abs() / hw_lane, time=time,
                    reactive=reactive, **motion)

    def _advance(self, state: HighwayState, action: Tensor, low: Tensor, high: Tensor) -> tuple[HighwayState, dict[str, Tensor]]:
        """One step of every sub-env: dynamics, observation, termination and reward.

        ``low`` and ``high`` are the action spec's bounds, read by the caller: the spec's lookups
        (TorchRL caches them in a dict that grows) must stay outside the compiled step, whose
        guards would otherwise fail on the second call and compile it again.

        Returns the state after the step and the step's outputs (observation, termination
        code, reward, flags).
        """
        cfg, bank, scen = self.config, self.bank, state.scenario
        action = torch.maximum(torch.minimum(action, high), low)
        dt = bank.dt[scen]
        new = rk4_step(state.ego, action, dt, cfg.vehicle, allow_reverse=cfg.allow_reverse)
        t = state.t + 1
        accel = (new.v - state.ego.v) / dt
        ev = self._evaluate(scen, t, new, accel, state.hint, self._window_centre, state.reactive)
        still = torch.where(new.v < cfg.standstill_speed, state.still + dt, 0.0)
        past_goal_time = ev["time"] > bank.goal_time[scen][:, 1]
        timeout = (t >= bank.horizon[scen]) | past_goal_time
        code = termination_code(
            ev["collision"], ev["offroad"], ev["in_goal"], (still > cfg.standstill_time) & ~ev["in_goal"], timeout)
        # A time-out truncates unless the goal's time interval is over (then the task failed).
        truncated = (code == int(Termination.TIMEOUT)) & ~past_goal_time
        terminated = (code != int(Termination.RUNNING)) & ~truncated
        reward = termination_reward(code, self._weights) + cfg.reward.progress * (ev["s"] - state.s)
        reward = reward + cfg.reward.lane_centre * ev["centre_error"]
        after = HighwayState(ego=new, accel=accel, still=still, s=ev["s"], t=t, scenario=scen, hint=ev["hint"],
                             reactive=ev["reactive"])
        return after, dict(code=code, reward=reward, terminated=terminated, truncated=truncated,
                           **{k: ev[k] for k in self.observation_entries})

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["action"]
        if torch.isnan(action).any():
            bad = torch.isnan(action).any(-1).nonzero()[:, 0].tolist()
            if self.config.invalid_action == "raise":
                raise ValueError(f"HighwayEnv: NaN in 'action' of sub-env(s) {bad[:10]}")
            action = torch.nan_to_num(action, nan=0.0)
        space = self.action_spec.space
        state, out = self._core(HighwayState.from_tensordict(tensordict["state"]), action, space.low, space.high)
        terminated, truncated = out["terminated"], out["truncated"]
        return TensorDict(
            {
                "observation": {k: out[k] for k in self.observation_entries},
                "termination": out["code"],
                "state": state.to_dict(),
                "reward": out["reward"][:, None],
                "done": (terminated | truncated)[:, None],
                "terminated": terminated[:, None],
                "truncated": truncated[:, None],
            },
            batch_size=self.batch_size, device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        B, dev = self.batch_size[0], self.device
        mask = None if tensordict is None else tensordict.get("_reset", None)
        which = torch.arange(B, device=dev) if mask is None else mask.reshape(B).nonzero()[:, 0]
        scen = self._draw(which)
        obs0 = self._obs0

        def fill(value: Tensor) -> Tensor:
            # Rows of the reset sub-envs; the others keep their values, as TorchRL merges
            # with the "_reset" mask.
            out = value.new_zeros((B, *value.shape[1:]))
            out[which] = value
            return out

        zero = torch.zeros(B, device=dev)
        flag = torch.zeros(B, 1, dtype=torch.bool, device=dev)
        return TensorDict(
            {
                "observation": {k: fill(obs0[k][scen]) for k in self.observation_entries},
                "termination": torch.zeros(B, dtype=torch.long, device=dev),
                "state": HighwayState(
                    ego=EgoState(*(fill(f[scen]) for f in self._ego0)), accel=zero, still=zero.clone(),
                    s=fill(obs0["s"][scen]), t=torch.zeros(B, dtype=torch.long, device=dev), scenario=fill(scen),
                    hint=fill(obs0["hint"][scen]), reactive=rx.free_slots(self.config.reactive.vehicles, which, fill)).to_dict(),
                "done": flag, "terminated": flag.clone(), "truncated": flag.clone(),
            },
            batch_size=self.batch_size, device=dev,
        )
