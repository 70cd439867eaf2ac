"""PPO (clipped objective, GAE, minibatch epochs): ``python -m sadrl.trainers.ppo [key=value ...]``.

Reads ``configs/ppo.yaml``; shares the loop of :func:`sadrl.trainers._on_policy.train` with A2C.
"""

from sadrl.trainers._on_policy import entry_point

main = entry_point("ppo")

if __name__ == "__main__":
    main()
