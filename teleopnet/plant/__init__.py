"""The plant boundary: an arm whose physics or hardware lives in another process (a *plant*).

A plant owns the arm's clock: each of its ticks it applies the newest command a site sent,
advances one period and publishes the arm's state; the site runs its tick on each state and
answers with the next command. The in-process Pinocchio arm (``teleopnet.arm``) stays the
default; the law objects, the safety layer and the telemetry do not know which one runs.

- :mod:`teleopnet.plant.messages`: the state and command messages (typed schemas, envelope,
  signing), their decoders and the reasons a message is refused;
- :mod:`teleopnet.plant.command`: the torque a plant applies for a command (impedance, effort)
  and its safe hold;
- :mod:`teleopnet.plant.mujoco_arm`: the arm as a MuJoCo model (built from the site's own
  Pinocchio model, so both integrate the same dynamics) — the external robot of
  ``teleop-plant`` (``sites/plant.py``);
- :mod:`teleopnet.plant.external`: the site's side: the arm whose step sends a command, the
  clock the plant's states drive, and the plant link on Zenoh.
"""
