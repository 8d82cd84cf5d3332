"""The PyBullet scenario simulator (DESIGN 12): scenario TOML in, recording with ground truth out.

``replay.sim.scenario`` (schema, pure) and ``replay.sim.motion`` (routes, follower, pure) import no
pybullet; the scene, sensors and recorder import it lazily when a simulation is built.
"""
