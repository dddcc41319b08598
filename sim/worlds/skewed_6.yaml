# Skewed viaduct: deck and rectangular piers (1.6 x 0.8 m) yawed by 20 degrees.
name: skewed-6
seed: 1
bridge:
  deck: {x: 9.0, y: 0.0, length: 24.0, width: 7.0, thickness: 0.8, soffit: 4.0, yaw_deg: 20}
  beams:
    - {x: 3.362, y: -2.052, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 110}
    - {x: 9.0, y: 0.0, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 110}
    - {x: 14.638, y: 2.052, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 110}
  columns:
    - {id: C1, x: 4.217, y: -4.401, width: 0.8, depth: 1.6, yaw_deg: 20}
    - {id: C2, x: 2.507, y: 0.297, width: 0.8, depth: 1.6, yaw_deg: 20}
    - {id: C3, x: 9.855, y: -2.349, width: 0.8, depth: 1.6, yaw_deg: 20}
    - {id: C4, x: 8.145, y: 2.349, width: 0.8, depth: 1.6, yaw_deg: 20}
    - {id: C5, x: 15.493, y: -0.297, width: 0.8, depth: 1.6, yaw_deg: 20}
    - {id: C6, x: 13.783, y: 4.401, width: 0.8, depth: 1.6, yaw_deg: 20}
  rails: true
robot: {model: burger, x: -0.867, y: -3.591, yaw_deg: 20}
camera: {width: 640, height: 480, hfov_deg: 60, rate_hz: 30}
