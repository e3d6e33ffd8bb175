# A camera shop on three machines: the ceiling sensors' PC, the compute PC (router,
# recorder, learning services, phone page) and the robot. `netrobot deploy render
# deploy/shop.yaml -o out/` writes each host's systemd units and Zenoh config;
# `netrobot up deploy/shop.yaml --host compute` runs that host's services supervised.
site: camera-shop    # the site: a shipped site's name or a site file beside this one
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
      - {name: segments, command: segments, args: ["--model", "models/current"]}
      - {name: formations, command: formations, args: ["--model", "models/current"]}
      - {name: behave, command: behave, args: ["--model", "models/current"]}
      - {name: phones, command: phones, args: ["--host", "0.0.0.0", "--port", "8443"]}
  sensors-1:
    address: 10.0.0.2
    services:
      # its own edge router: cut off from the site, its services still talk and its
      # buffer still records (netrobot merge joins the buffer and the central recording)
      - {name: router, command: router}
      # only what its acl lets sensors-1 read: a netrobot/** subscriber would be refused
      - {name: buffer, command: record,
         args: ["-o", "recordings/sensors-1", "netrobot/camera-shop/perception/**"]}
      - {name: kinect-1, command: kinect, args: ["--sensor", "kinect-1"]}
      - {name: detect-1, command: detect, args: ["--sensor", "kinect-1"]}
  robot:
    address: 10.0.0.3
    services:
      - {name: router, command: router}
      - {name: buffer, command: record,
         args: ["-o", "recordings/robot", "netrobot/camera-shop/robot/**"]}
      - {name: robot, command: robot, args: ["--id", "robot-1"]}
# A host listed here may put only on its own services' keys (the detector's host on
# perception/detections/kinect-1, the robot's on robot/state/robot-1, each service on its
# own liveliness and health keys: see deploy/README.md) and read what it subscribes.
acl:
  sensors-1:
    subscribe: ["perception/**"]
  robot:
    subscribe: ["behaviour/action/robot-1", "perception/**", "behaviour/customer_action/**",
                "robot/**"]
