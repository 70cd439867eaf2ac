"""Where the wall time of an A2C run goes, by timers around the trainer's phases (no profiler).

    python scripts/time_a2c_phases.py [KEY=VALUE ...]     (overrides of ``a2c_scratch``)

Runs ``sadrl.trainers.a2c`` with ``--config-name a2c_scratch`` and the overrides in this process
and prints, with the machine, the load average and the command, the imports' time, the run's wall
time and the time spent in each of: loading the sets, building the env, building the collector
(compiling the env core, the pilot and the shield), the test evaluations (``test_figures``), their
media (``log_test_media``, the GIF inside it) and checkpoints, and of the learner's side of each
batch: the advantages, the loss's forward pass, the gradient step (backward and Adam), the policy's
statistics, the episode statistics and the logger's row. The rest is collecting.
The code measured is the ``sadrl`` this script imports (``PYTHONPATH=CHECKOUT`` times another one).
Not a test.
"""

from __future__ import annotations

import os
import sys
import time

T0 = time.perf_counter()


def main() -> int:
    os.environ.setdefault("WANDB_MODE", "offline")
    import sadrl
    import sadrl.trainers.a2c as a2c
    import sadrl.trainers.checkpoints as checkpoints
    import sadrl.trainers.evaluation as evaluation
    import sadrl.trainers.media as media
    import sadrl.trainers.returns as returns
    import sadrl.trainers.run_logging as run_logging
    import sadrl.trainers.setup as setup
    import sadrl.trainers.updates as updates
    import sadrl.video as video
    from sadrl.bench import Timer, machine_info
    from sadrl.trainers.compose import compose_config

    imports = time.perf_counter() - T0
    timers: dict[str, Timer] = {}
    for module, name, label in [
            (setup, "scenario_banks", "scenario_banks"), (setup, "train_env", "train_env"),
            (setup, "make_collector", "make_collector"), (evaluation, "test_figures", "test_figures"),
            (media, "log_test_media", "log_test_media"), (video, "write_video", "  write_video"),
            (checkpoints, "save_checkpoint", "save_checkpoint"), (returns, "decision_advantages", "advantages"),
            (a2c.A2CLoss, "forward", "loss forward"), (updates, "gradient_step", "gradient_step"),
            (run_logging, "policy_statistics", "policy_statistics"), (run_logging.EpisodeStats, "update", "episode stats"),
            (run_logging, "log_metrics", "log_metrics")]:
        fn, timers[label] = getattr(module, name), Timer()
        timed = timers[label].wrap(fn)
        for holder in (module, a2c):  # the trainer holds its own names of what it imported
            if getattr(holder, name, None) is fn:
                setattr(holder, name, timed)
    cfg = compose_config("a2c_scratch", sys.argv[1:])
    load = os.getloadavg()[0]
    start = time.perf_counter()
    a2c.main(cfg)
    run = time.perf_counter() - start
    info = machine_info(cfg.device)
    print(f"code: {os.path.dirname(os.path.dirname(sadrl.__file__))}")
    print(f"machine: {info['cpu']}, {info['cores']} cores, torch {info['torch']}; load before {load:.2f}")
    print(f"command: python scripts/time_a2c_phases.py {' '.join(sys.argv[1:])}")
    print(f"imports {imports:6.2f} s")
    print(f"the run {run:6.2f} s, of which:")
    for label, timer in timers.items():
        print(f"  {label:<18} {timer.seconds:6.2f} s")
    outer = sum(timer.seconds for label, timer in timers.items() if not label.startswith(" "))  # write_video: inside the media
    print(f"  {'collecting':<18} {run - outer:6.2f} s (the rest)")
    print(f"in all  {time.perf_counter() - T0:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
