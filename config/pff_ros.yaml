# Parameters of the pff_ros nodes:  ros2 run pff_ros <node> --ros-args --params-file config/pff_ros.yaml
# (after colcon build: $(ros2 pkg prefix pff_ros)/share/pff_ros/config/pff_ros.yaml)
/**:
  ros__parameters:
    device: microcilia          # config/devices/<name>.yaml, the same on every node
pff_planner:
  ros__parameters:
    family: auto                # auto | squeeze | radial | elliptic | ufo | grammar
    goal: pose                  # pose | orientation (row-controlled arrays: the best partial pose)
    min_clearance: 2.0          # deg of orientation error plans keep where two extra steps buy it; 0 = the shortest plan
    verify: true
    trials: 200
    seed: 0
    position_tolerance: 0.0     # m; 0 = 2 % of the part radius
    angle_tolerance: 0.0        # rad; 0 = 0.02 rad
    part.name: chip_4x2mm       # config/parts.yaml
pff_field_compiler:
  ros__parameters:
    heartbeat_hz: 10.0
    nearest: false              # approximate unrealisable fields instead of refusing them
    frame_id: pff_array
    marker_stride: 1
pff_array:
  ros__parameters:
    part.name: chip_4x2mm
    parts: 1
    seed: 0
    rate_hz: 100.0
    watchdog_timeout: 1.0       # s without a command -> all actuators off
    drop_probability: 0.0       # injected fault: lost commands
    pose_noise: 0.0             # injected fault: noise on published poses (m)
    publish_clock: false
    time_scale: 1.0
    frame_id: pff_array
