# Site description: the reference paper's camera shop as its installation would write it.
# A door, a service counter and three camera displays (Sony, Panasonic, Canon), under twelve
# ceiling Kinect v2 sensors at 3 m with overlapping views. Nothing here is simulated: the
# simulator's people and dialogue are in scenarios/camera-shop.yaml, which names this site.
# Coordinates: metres in the site's world frame, x along the 6 m front wall (door side), y into
# the room, z up; angles in degrees counter-clockwise from +x.
# `name` is the site's name on the bus: every key is netrobot/<name>/...
name: camera-shop
description: Camera shop of the reference study (door, service counter, Sony, Panasonic, Canon).

room:
  width: 6.0
  depth: 4.5
  wall_height: 3.0
  door: {name: door, x: 0.7, y: 0.4, facing_deg: 90}
  counter: {name: service_counter, x: 5.2, y: 0.9, width: 1.2, depth: 0.6, height: 1.0}
  shopkeeper_home: {name: service_counter, x: 5.2, y: 1.65, facing_deg: 180}
  obstacles:
    - {name: pillar, x: 3.0, y: 2.4, width: 0.3, depth: 0.3, height: 3.0}

displays:
  - product: sony
    table: {name: sony_table, x: 1.2, y: 4.05, width: 1.0, depth: 0.5, height: 0.9}
    viewpoint: {name: sony, x: 1.2, y: 3.2, facing_deg: 90}
  - product: panasonic
    table: {name: panasonic_table, x: 3.2, y: 4.05, width: 1.0, depth: 0.5, height: 0.9}
    viewpoint: {name: panasonic, x: 3.2, y: 3.2, facing_deg: 90}
  - product: canon
    table: {name: canon_table, x: 5.55, y: 3.1, width: 0.5, depth: 1.0, height: 0.9}
    viewpoint: {name: canon, x: 4.7, y: 3.1, facing_deg: 0}

products:
  - id: sony
    brand: Sony
    model: Cyber-shot RX100
    attributes:
      price: 650 dollars
      colours: black and silver
      weight: 240 grams
      zoom: 2.9 times optical zoom
      battery: about 350 shots per charge
      storage: SD and Memory Stick cards
      video: 4K video at 30 frames per second
      resolution: 20 megapixels
      lens: a fixed Zeiss 24 to 70 millimetre lens
      size: pocket size
      low_light: very good thanks to the one-inch sensor
      waterproof: not waterproof
      screen: a tilting screen you can flip up for selfies
      wifi: Wi-Fi and NFC
      viewfinder: a pop-up electronic viewfinder
      stabilisation: optical image stabilisation
      burst: 24 frames per second
      release: last year
      accessories: a battery and a USB cable
      charging: USB charging
      audience: travellers who want great pictures in their pocket
      warranty: one year
      discount: ten percent off this week
      autofocus: a fast hybrid autofocus
      touchscreen: no touch screen
      weather_sealing: no weather sealing
      manual_controls: full manual controls with a control ring
  - id: panasonic
    brand: Panasonic
    model: Lumix FZ80
    attributes:
      price: 400 dollars
      colours: black only
      weight: 620 grams
      zoom: 60 times optical zoom
      battery: about 330 shots per charge
      storage: SD cards
      video: 4K video
      resolution: 18 megapixels
      lens: a built-in 20 to 1200 millimetre Leica lens
      size: a bridge camera, bigger than a compact
      low_light: fine in daylight, a bit noisy in the dark
      waterproof: not waterproof
      screen: a fixed touch screen
      wifi: Wi-Fi and Bluetooth
      viewfinder: an electronic viewfinder
      stabilisation: five-axis hybrid stabilisation
      burst: 10 frames per second
      release: two years ago
      accessories: a lens cap, a strap and a battery
      charging: USB charging
      audience: people who want a huge zoom for wildlife and sports
      warranty: two years
      discount: a free memory card
      autofocus: a quick contrast autofocus
      touchscreen: a touch screen
      weather_sealing: no weather sealing
      manual_controls: manual controls with a mode dial
  - id: canon
    brand: Canon
    model: EOS 90D
    attributes:
      price: 1200 dollars for the body
      colours: black
      weight: 700 grams
      zoom: depends on the lens you choose
      battery: about 1300 shots per charge
      storage: SD cards
      video: 4K video without crop
      resolution: 32 megapixels
      lens: interchangeable EF lenses, sold separately
      size: a full-size DSLR
      low_light: excellent with the large sensor
      waterproof: not waterproof but weather resistant
      screen: a fully articulated touch screen
      wifi: Wi-Fi and Bluetooth
      viewfinder: an optical viewfinder
      stabilisation: stabilisation in the lens
      burst: 10 frames per second
      release: this year
      accessories: a battery, a charger and a strap
      charging: a separate battery charger
      audience: enthusiasts who want full creative control
      warranty: two years
      discount: a free bag with the body
      autofocus: dual pixel autofocus that tracks faces
      touchscreen: a touch screen
      weather_sealing: some weather sealing
      manual_controls: full manual controls with two dials

sensors:
  # 4 x 3 grid, 1.5 m apart: at head height (1.3 m below a sensor) one sees 1.8 x 1.5 m,
  # so heads are covered everywhere with overlaps for hand-over between sensors.
  - {id: kinect-1, model: kinect_v2, x: 0.75, y: 0.8, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-2, model: kinect_v2, x: 2.25, y: 0.8, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-3, model: kinect_v2, x: 3.75, y: 0.8, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-4, model: kinect_v2, x: 5.25, y: 0.8, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-5, model: kinect_v2, x: 0.75, y: 2.25, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-6, model: kinect_v2, x: 2.25, y: 2.25, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-7, model: kinect_v2, x: 3.75, y: 2.25, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-8, model: kinect_v2, x: 5.25, y: 2.25, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-9, model: kinect_v2, x: 0.75, y: 3.7, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-10, model: kinect_v2, x: 2.25, y: 3.7, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-11, model: kinect_v2, x: 3.75, y: 3.7, height_m: 3.0, yaw_deg: 0}
  - {id: kinect-12, model: kinect_v2, x: 5.25, y: 3.7, height_m: 3.0, yaw_deg: 0}

robot:
  # where the robot waits when it has nothing to do (a named place), and its footprint
  home: service_counter
  radius_m: 0.25
