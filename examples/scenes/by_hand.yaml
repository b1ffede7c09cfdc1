# A hand-written scene (asdflow-scene/1): a road, a building, a car turning slightly and a
# mesh-file object that leaves the world after 0.2 s. Render it with
#   asdflow-gt render-sequence --scene examples/scenes/by_hand.yaml --out out/by_hand
# Units: metres, seconds, degrees. World: x forward, y left, z up. See docs/rendering.md (asdflow_gt/render/scene/).
format: asdflow-scene/1
name: by_hand
seed: null
frame_rate_hz: 5.0
n_frames: 3
rig:
  trajectory:
    waypoints:
    - {t: 0.0, xyz: [0, 0, 0], yaw_deg: 0}
    - {t: 0.4, xyz: [2, 0, 0], yaw_deg: 5}
  cameras:
  - {name: front, xyz: [1.5, 0, 1.6], yaw_deg: 0, pitch_deg: 0, hfov_deg: 80, width: 64, height: 48}
background:
- {class_name: road, shape: {kind: slab, size: [100, 20, 0.2]}, material: {texture: asphalt}}
- {class_name: building, shape: {kind: building, size: [10, 8, 12]}, xyz: [30, 12, 0]}
objects:
- instance_id: 7
  class_name: car
  shape: {kind: car, size: [4.5, 1.8, 1.5]}
  material: {texture: paint, color: [0.8, 0.1, 0.1], seed: 2}
  trajectory:
    waypoints:
    - {t: 0.0, xyz: [12, -1.7, 0], yaw_deg: 0}
    - {t: 0.4, xyz: [14, -1.7, 0], yaw_deg: 10}
- instance_id: 9
  class_name: truck
  shape: {kind: mesh, mesh: box.obj}
  trajectory:
    waypoints:
    - {t: 0.0, xyz: [20, 2, 1], yaw_deg: 0}
    - {t: 0.2, xyz: [20, 2.5, 1], yaw_deg: 0}
