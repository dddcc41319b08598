# viaduct_2 with one round pier: C1 is a cylinder 1 m across, C2 the same 1 m square column.
# C1's four quadrant views follow the robot's start heading (its yaw_deg defaults to it).
name: round-2
seed: 0
bridge:
  deck: {x: 3.0, y: 0.0, length: 12.0, width: 7.0, thickness: 0.8, soffit: 4.0, yaw_deg: 0}
  beams:
    - {x: 3.0, y: 0.0, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 90}
  columns:
    - {id: C1, x: 3.0, y: -2.5, shape: round, diameter: 1.0}
    - {id: C2, x: 3.0, y: 2.5, width: 1.0, depth: 1.0}
  rails: true
robot: {model: burger, x: -1.5, y: 0.0, yaw_deg: 0}
camera: {width: 640, height: 480, hfov_deg: 60, rate_hz: 30}
