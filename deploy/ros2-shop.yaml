# A camera shop whose robot is a ROS 2 robot (Nav2 on rmw_zenoh), with no bridge: the robot's
# own Zenoh router links to the site router like any host, and `netrobot ros2` on the compute
# PC speaks ROS 2's wire format on the shared bus (goals on /goal_pose, speech on /speech,
# the robot's /amcl_pose or /odom as robot/state/robot-1). The recorder keeps the robot's
# ROS 2 topics (domain 0) beside netrobot's. See deploy/README.md, "A ROS 2 robot".
site: camera-shop
router: compute
security:
  tls: true
  auth: true
hosts:
  compute:
    address: 10.0.0.1
    port: 7447
    services:
      - {name: router, command: router}
      - {name: recorder, command: record,
         args: ["-o", "recordings/central", "--ros2-domain", "0"]}
      - {name: tracker, command: track}
      - {name: segments, command: segments, args: ["--model", "models/current"]}
      - {name: formations, command: formations, args: ["--model", "models/current"]}
      - {name: behave, command: behave, args: ["--model", "models/current"]}
      - {name: phones, command: phones, args: ["--host", "0.0.0.0", "--port", "8443"]}
      - {name: ros2-robot, command: ros2, args: ["--robot-id", "robot-1", "--domain-id", "0"]}
  sensors-1:
    address: 10.0.0.2
    services:
      - {name: router, command: router}
      - {name: buffer, command: record,
         args: ["-o", "recordings/sensors-1", "netrobot/camera-shop/perception/**"]}
      - {name: kinect-1, command: kinect, args: ["--sensor", "kinect-1"]}
      - {name: detect-1, command: detect, args: ["--sensor", "kinect-1"]}
  # The ROS 2 robot runs no netrobot service: its rmw_zenohd connects to the site router
  # with this host's certificate and password (render writes them into
  # out/nav2-robot/client.json5; copy its connect and transport sections into the robot's
  # ZENOH_ROUTER_CONFIG_URI file).
  nav2-robot:
    address: 10.0.0.4
    services: []
acl:
  sensors-1:
    subscribe: ["perception/**"]
