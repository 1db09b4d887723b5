"""Real arms behind rac's Controller contract: :mod:`rac.hw.franka` drives a Franka (FR3, Panda)
through pylibfranka (extra ``franka``), :mod:`rac.hw.command` shapes the torque on its way
(start ramp, low-pass, torque-rate limit).

A layer between :mod:`rac.viz` and :mod:`rac.sim`: it uses the controllers and the robot
model, and records into :class:`rac.sim.SimulationResult` (so ``rac view`` replays a run on
the arm as it replays a simulation); experiments and the CLI use it, nothing below imports it.
pylibfranka is imported only when a connection is made.
"""
