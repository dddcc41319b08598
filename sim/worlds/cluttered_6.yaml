# viaduct_6 with boxes and posts on the floor (obstacles the planner must avoid).
name: cluttered-6
seed: 0
bridge:
  deck: {x: 9.0, y: 0.0, length: 24.0, width: 7.0, thickness: 0.8, soffit: 4.0, yaw_deg: 0}
  beams:
    - {x: 3.0, y: 0.0, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 90}
    - {x: 9.0, y: 0.0, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 90}
    - {x: 15.0, y: 0.0, length: 7.0, width: 0.8, depth: 0.9, yaw_deg: 90}
  columns:
    - {id: C1, x: 3.0, y: -2.5, width: 1.0, depth: 1.0}
    - {id: C2, x: 3.0, y: 2.5, width: 1.0, depth: 1.0}
    - {id: C3, x: 9.0, y: -2.5, width: 1.0, depth: 1.0}
    - {id: C4, x: 9.0, y: 2.5, width: 1.0, depth: 1.0}
    - {id: C5, x: 15.0, y: -2.5, width: 1.0, depth: 1.0}
    - {id: C6, x: 15.0, y: 2.5, width: 1.0, depth: 1.0}
  rails: true
clutter:
  - {type: box, x: 6.0, y: 0.9, size: [0.6, 0.6, 0.5], yaw_deg: 15, label: nonbridge}
  - {type: box, x: 0.6, y: -2.9, size: [1.0, 0.8, 0.8], yaw_deg: 0, label: nonbridge}
  - {type: box, x: 18.4, y: 2.2, size: [0.8, 1.2, 1.0], yaw_deg: -20, label: nonbridge}
  - {type: box, x: 12.0, y: 5.6, size: [2.4, 1.0, 1.6], yaw_deg: 5, label: nonbridge}
  - {type: cylinder, x: 12.0, y: -0.9, radius: 0.15, height: 1.2, label: nonstructural}
  - {type: cylinder, x: 9.0, y: 4.7, radius: 0.08, height: 3.0, label: nonstructural}
  - {type: cylinder, x: 16.8, y: -4.6, radius: 0.3, height: 0.9, label: nonstructural}
robot: {model: burger, x: -1.5, y: 0.0, yaw_deg: 0}
camera: {width: 640, height: 480, hfov_deg: 60, rate_hz: 30}
