# The camera shop with a RealSense sensor PC beside the Kinect one: each sensor PC runs its
# camera's driver (`kinect --driver ...`) and that sensor's detector. `netrobot deploy
# render deploy/realsense-shop.yaml -o out/` writes both hosts' units and Zenoh configs.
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
      - {name: recorder, command: record, args: ["-o", "recordings/central"]}
      - {name: tracker, command: track}
  sensors-1:
    address: 10.0.0.2
    services:
      - {name: kinect-1, command: kinect, args: ["--driver", "freenect", "--sensor", "kinect-1"]}
      - {name: detect-1, command: detect, args: ["--sensor", "kinect-1"]}
  sensors-rs:
    address: 10.0.0.4
    services:
      - {name: camera-2, command: kinect,
         args: ["--driver", "realsense", "--serial", "123456789012", "--sensor", "kinect-2"]}
      - {name: detect-2, command: detect, args: ["--sensor", "kinect-2"]}
acl:
  sensors-1: {subscribe: ["perception/**"]}
  sensors-rs: {subscribe: ["perception/**"]}
