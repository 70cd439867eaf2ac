"""The shield's following-distance rule (after RSS's longitudinal rule), a pure function of the observation."""

from __future__ import annotations

import torch
from torch import Tensor

from sadrl.envs import observation as ob

__all__ = ["following_times"]


def following_times(v: Tensor, gap: Tensor, rel: Tensor, present: Tensor, accel: Tensor, cfg,
                    direction: Tensor, before_crossing: Tensor, brake: float, sight: float | None = None) -> Tensor:
    """``(12, B)``: ``horizon * gap / needed`` where an option leaves less than the RSS distance to a lead, else inf.

    ``needed`` = what the ego travels in ``cfg.reaction_time`` under the option's acceleration,
    plus its stop from the speed then at ``brake``, minus the lead's stop from its speed at
    ``cfg.lead_decel``, plus ``cfg.min_gap``. The lead watched: keep lane, the own lane's; a new
    change, the target lane's; a running change, the target lane's until the ego has crossed into
    it, then the own lane's. The value ranks unsafe options (the closer to ``needed``, the later),
    for the shield's "those that collide latest stay allowed". With ``sight``, a lane without a
    lead in view counts as if a stopped vehicle stood ``sight`` metres ahead in it (the ego can
    always stop within the distance it sees), which caps the speed near
    ``sqrt(2 * brake * sight)``.

    Args:
        v: ``(B,)`` ego speed [m/s]; gap, rel, present: ``(6, B)`` the neighbours (batch last);
        accel: ``(4,)`` the longitudinal parts' accelerations; cfg: the :class:`ShieldConfig`;
        direction: ``(B,)`` the running lane change (+1 left, -1 right, 0 none);
        before_crossing: ``(B,)`` bool, a running change that has not crossed yet;
        brake: the hardest deceleration of the options [m/s^2].
        sight: where an empty lane's view ends [m] (the sensor range), or None: empty lanes are free.
    """
    rho = cfg.reaction_time
    a = accel[:, None]  # (4, 1)
    v_r = (v + a * rho).clamp_min(0.0)  # (4, B) after the reaction time
    travelled = torch.where(v_r > 0, v * rho + 0.5 * a * rho * rho, v * v / (2 * (-a).clamp_min(1e-6)))
    ego_stop = travelled + v_r * v_r / (2 * brake)
    rows = []
    for slot in ("lead", "left_lead", "right_lead"):
        k = ob.SLOT_INDEX[slot]
        seen = present[k]
        v_lead = torch.where(seen, v + rel[k], 0.0).clamp_min(0.0)  # an unseen lead: stopped, at the view's end
        g = gap[k] if sight is None else torch.where(seen, gap[k], sight)
        watched = seen if sight is None else torch.ones_like(seen)
        needed = (ego_stop - v_lead * v_lead / (2 * cfg.lead_decel)).clamp_min(0.0) + cfg.min_gap
        t = torch.where(watched & (g < needed), cfg.horizon * g / needed, torch.inf)
        rows.append(t)
    own, left, right = rows
    running = torch.where(before_crossing, torch.where(direction > 0, left, right), own)
    active = direction != 0
    own = torch.where(active, running, own)
    return torch.cat((own, torch.where(active, running, left), torch.where(active, running, right)), dim=0)
