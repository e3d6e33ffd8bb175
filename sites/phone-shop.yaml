# A long, narrow phone shop: the door in the short left-hand wall, the service desk at the far
# end, two phone displays along each long wall and an accessory rack. Six ceiling sensors of
# both Kinect generations (three turned 90 degrees to lie along the room's short side) at
# 2.8-3.2 m, overlapping. Fictional brands and phones.
# Coordinates: metres, x along the 8 m front wall from the door end, y into the room (3.5 m);
# angles in degrees counter-clockwise from +x.
# `name` is the site's name on the bus: every key is netrobot/<name>/...
# The simulator's people and dialogue for this shop are in scenarios/phone-shop.yaml.
name: phone-shop
description: Long narrow phone shop (side door, service desk at the far end, four phones).
room:
  width: 8.0
  depth: 3.5
  wall_height: 3.2
  door: {name: entrance, x: 0.45, y: 1.75, facing_deg: 0}
  counter: {name: service_desk, x: 7.3, y: 2.3, width: 0.6, depth: 1.4, height: 1.05}
  shopkeeper_home: {name: service_desk, x: 6.45, y: 2.3, facing_deg: 180}
  obstacles:
    - {name: case_rack, x: 6.3, y: 0.2, width: 0.9, depth: 0.35, height: 1.8}
    - {name: charging_bar, x: 0.25, y: 3.0, width: 0.5, depth: 0.9, height: 1.1}

displays:
  - product: aurora
    table: {name: aurora_table, x: 2.1, y: 0.3, width: 1.1, depth: 0.5, height: 0.95}
    viewpoint: {name: aurora, x: 2.1, y: 1.05, facing_deg: 270}
  - product: nimbus
    table: {name: nimbus_table, x: 4.2, y: 0.3, width: 1.1, depth: 0.5, height: 0.95}
    viewpoint: {name: nimbus, x: 4.2, y: 1.05, facing_deg: 270}
  - product: pebble
    table: {name: pebble_table, x: 2.9, y: 3.2, width: 1.1, depth: 0.5, height: 0.95}
    viewpoint: {name: pebble, x: 2.9, y: 2.45, facing_deg: 90}
  - product: orbit
    table: {name: orbit_table, x: 5.0, y: 3.2, width: 1.1, depth: 0.5, height: 0.95}
    viewpoint: {name: orbit, x: 5.0, y: 2.45, facing_deg: 90}

products:
  - id: aurora
    brand: Lumora
    model: Aurora 12 Pro
    attributes:
      price: 999 dollars
      colours: midnight blue, silver and rose gold
      storage: 256 gigabytes, with a 512 gigabyte option
      battery: a 4800 milliamp hour battery that lasts about a day and a half
      camera: a triple camera with a 50 megapixel main sensor and 5 times zoom
      selfie_camera: a 32 megapixel selfie camera
      screen: a 6.7 inch OLED screen at 120 hertz
      weight: 205 grams
      network: 5G
      charging: 65 watt fast charging and wireless charging
      water_resistance: IP68, so it survives half an hour under water
      warranty: two years
      processor: the newest Lumora X3 chip
      updates: five years of software updates
      dual_sim: dual SIM with one eSIM
      headphone_jack: no headphone jack
      fingerprint: a fingerprint reader under the screen
      in_the_box: a USB-C cable and a clear case
      release: this spring
      trade_in: up to 300 dollars for your old phone
  - id: nimbus
    brand: Cirrus
    model: Nimbus 8
    attributes:
      price: 549 dollars
      colours: cloud white and storm grey
      storage: 128 gigabytes plus a memory card slot
      battery: a 5000 milliamp hour battery that lasts about two days
      camera: a dual camera with a 48 megapixel main sensor
      selfie_camera: a 16 megapixel selfie camera
      screen: a 6.4 inch LCD screen at 90 hertz
      weight: 190 grams
      network: 5G
      charging: 33 watt fast charging
      water_resistance: IP54, fine in the rain but not for swimming
      warranty: one year
      processor: a mid-range Cirrus C7 chip
      updates: three years of software updates
      dual_sim: two physical SIM slots
      headphone_jack: a headphone jack
      fingerprint: a fingerprint reader in the power button
      in_the_box: a charger and a USB-C cable
      release: last autumn
      trade_in: up to 150 dollars for your old phone
  - id: pebble
    brand: Kestrel
    model: Pebble Mini
    attributes:
      price: 329 dollars
      colours: sage green, coral and black
      storage: 64 gigabytes plus a memory card slot
      battery: a 3500 milliamp hour battery that lasts a full day
      camera: a single 24 megapixel camera
      selfie_camera: an 8 megapixel selfie camera
      screen: a compact 5.4 inch OLED screen
      weight: 140 grams
      network: 4G only, no 5G
      charging: 18 watt charging
      water_resistance: IP67, so a quick drop in water is fine
      warranty: one year
      processor: an efficient Kestrel K2 chip
      updates: two years of software updates
      dual_sim: a single SIM slot
      headphone_jack: a headphone jack
      fingerprint: face unlock only, no fingerprint reader
      in_the_box: a charger, a cable and a wrist strap
      release: two years ago
      trade_in: up to 80 dollars for your old phone
  - id: orbit
    brand: Solace
    model: Orbit Fold
    attributes:
      price: 1499 dollars
      colours: graphite and ice blue
      storage: 512 gigabytes
      battery: a 4400 milliamp hour battery that lasts about a day
      camera: a triple camera with a 50 megapixel main sensor and 3 times zoom
      selfie_camera: two 10 megapixel selfie cameras, one on each screen
      screen: a 7.6 inch folding inner screen and a 6.2 inch outer screen
      weight: 245 grams
      network: 5G
      charging: 25 watt fast charging and wireless charging
      water_resistance: IPX8, water resistant but not dust proof
      warranty: two years with one free screen repair
      processor: the top Solace Z1 chip
      updates: four years of software updates
      dual_sim: dual SIM with one eSIM
      headphone_jack: no headphone jack
      fingerprint: a fingerprint reader in the side button
      in_the_box: a USB-C cable and a folding stand case
      release: last month
      trade_in: up to 400 dollars for your old phone

sensors:
  - {id: ceiling-1, model: kinect_v2, x: 1.25, y: 1.75, height_m: 3.2, yaw_deg: 90}
  - {id: ceiling-2, model: kinect_v1, x: 3.0, y: 0.95, height_m: 3.0, yaw_deg: 90}
  - {id: ceiling-3, model: kinect_v1, x: 3.0, y: 2.55, height_m: 3.0, yaw_deg: 90}
  - {id: ceiling-4, model: kinect_v2, x: 4.8, y: 0.95, height_m: 2.8, yaw_deg: 0}
  - {id: ceiling-5, model: kinect_v2, x: 4.8, y: 2.55, height_m: 2.8, yaw_deg: 0}
  - {id: ceiling-6, model: kinect_v2, x: 6.85, y: 1.75, height_m: 3.1, yaw_deg: 90}

robot:
  home: service_desk
  radius_m: 0.25
