# A long, narrow phone shop: the door in the short left-hand wall, the service desk at the far
# end, two phone displays along each long wall and an accessory rack. Six ceiling sensors of
# both Kinect generations (three turned 90 degrees to lie along the room's short side) at
# 2.8-3.2 m, overlapping. Fictional brands and phones.
# Coordinates: metres, x along the 8 m front wall from the door end, y into the room (3.5 m);
# angles in degrees counter-clockwise from +x.
name: phone-shop
description: Long narrow phone shop (side door, service desk at the far end, four phones).
site: shop2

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

behaviour:
  walk_speed: {mean: 1.0, sd: 0.15, low: 0.7, high: 1.3}
  max_accel: 0.7
  body_height: {mean: 1.70, sd: 0.10, low: 1.45, high: 1.98}
  shoulder_width: {mean: 0.45, sd: 0.04, low: 0.35, high: 0.55}
  standing_jitter_m: 0.02
  speaking_rate_wps: {mean: 2.8, sd: 0.35, low: 1.9, high: 3.8}
  reaction_delay_s: {mean: 0.8, sd: 0.25, low: 0.3, high: 1.8}
  browse_s: {mean: 9.0, sd: 3.5, low: 3.0, high: 20.0}
  proactive_share: 0.35
  p_decline_help: 0.3
  p_wander: 0.15
  questions_per_product: {mean: 3.0, sd: 1.4, low: 1, high: 7}
  products_per_visit: {mean: 2.2, sd: 1.0, low: 1, high: 4}
  p_customer_farewell: 0.8

asr: {correct: 0.60, minor: 0.27, nonsense: 0.13}

dialogue:
  greetings: ["hi welcome in", "hello welcome to the phone shop", "good afternoon come on in", "hey there welcome", "good morning how are you"]
  offers_help: ["can I help you find a phone", "are you looking for a new phone", "do you need any help", "shall I show you something", "anything I can help you with today"]
  customer_declines: ["no thanks just looking", "I'm fine thank you", "just browsing for now", "not yet thanks"]
  customer_accepts: ["yes please", "yes I need a new phone", "actually yes I have a question", "sure tell me about this one"]
  customer_calls: ["excuse me", "hi can you help me", "sorry could you come over here", "hello can I ask you something"]
  introductions: ["this is the {brand} {model}", "this one is the {model} by {brand}", "that's the {brand} {model} one of our best sellers"]
  customer_farewells: ["thanks I'll think about it", "thank you that was helpful", "ok thanks bye", "I'll come back at the weekend"]
  shopkeeper_farewells: ["thanks for stopping by", "have a great day", "see you soon", "bye come back any time"]
  intents:
    - id: ask_price
      paraphrases: ["how much is this phone", "what does this one cost", "what's the price", "is it expensive", "how much is it"]
      answers: ["it's {price}", "this one is {price}", "the price is {price}"]
    - id: ask_colours
      paraphrases: ["what colours does it come in", "do you have it in another colour", "which colours are there", "does it come in green"]
      answers: ["it comes in {colours}", "we have it in {colours}", "you can choose {colours}"]
    - id: ask_storage
      paraphrases: ["how much storage does it have", "how many photos can I keep on it", "is there enough memory", "can I add a memory card", "how many gigabytes is it"]
      answers: ["it has {storage}", "you get {storage}", "storage is {storage}"]
    - id: ask_battery
      paraphrases: ["how long does the battery last", "what's the battery like", "will it last all day", "is the battery big"]
      answers: ["it has {battery}", "you get {battery}", "there's {battery}"]
    - id: ask_camera
      paraphrases: ["how good is the camera", "does it take nice photos", "how many cameras does it have", "can it zoom", "is the camera any good"]
      answers: ["it has {camera}", "on the back there's {camera}", "you get {camera}"]
    - id: ask_selfie
      paraphrases: ["what's the front camera like", "is it good for selfies", "how good are video calls on it", "does the selfie camera work well"]
      answers: ["it has {selfie_camera}", "on the front there's {selfie_camera}", "for selfies you get {selfie_camera}"]
    - id: ask_screen
      paraphrases: ["how big is the screen", "what kind of display is it", "is the screen bright", "is the screen smooth", "how large is the display"]
      answers: ["it has {screen}", "the display is {screen}", "you get {screen}"]
    - id: ask_weight
      paraphrases: ["how heavy is it", "is it light", "how much does it weigh", "is it heavy in the hand"]
      answers: ["it weighs {weight}", "it's {weight}", "only {weight}"]
    - id: ask_network
      paraphrases: ["does it have 5G", "is it a 5G phone", "does it work on the fast network", "will it be fast on mobile data"]
      answers: ["it supports {network}", "network wise it's {network}", "it's {network}"]
    - id: ask_charging
      paraphrases: ["how fast does it charge", "does it have wireless charging", "how long to charge it", "does it support fast charging"]
      answers: ["it has {charging}", "it supports {charging}", "you get {charging}"]
    - id: ask_water
      paraphrases: ["is it waterproof", "can I take it in the rain", "what if I drop it in water", "is it water resistant", "can I use it in the pool"]
      answers: ["it's rated {water_resistance}", "the rating is {water_resistance}", "it has {water_resistance}"]
    - id: ask_warranty
      paraphrases: ["does it come with a warranty", "how long is the guarantee", "what if it breaks", "is there a warranty"]
      answers: ["you get {warranty} of warranty", "the warranty is {warranty}", "it's covered for {warranty}"]
    - id: ask_processor
      paraphrases: ["is it fast", "what processor does it have", "is it good for games", "does it lag"]
      answers: ["it runs on {processor}", "inside there's {processor}", "it has {processor}"]
    - id: ask_updates
      paraphrases: ["how long will it get updates", "will it get new software", "how many years of updates", "will it stay secure"]
      answers: ["it gets {updates}", "the maker promises {updates}", "you get {updates}"]
    - id: ask_dual_sim
      paraphrases: ["can I use two SIM cards", "is it dual SIM", "does it take an eSIM", "can I have a work and a personal number"]
      answers: ["it has {dual_sim}", "this one is {dual_sim}", "you get {dual_sim}"]
    - id: ask_headphones
      paraphrases: ["does it have a headphone jack", "can I plug in my headphones", "is there a headphone socket", "do I need wireless earbuds"]
      answers: ["it has {headphone_jack}", "this model has {headphone_jack}", "there's {headphone_jack}"]
    - id: ask_unlock
      paraphrases: ["does it have a fingerprint reader", "how do I unlock it", "does it have face unlock", "where is the fingerprint sensor"]
      answers: ["it has {fingerprint}", "you unlock it with {fingerprint}", "there's {fingerprint}"]
    - id: ask_in_the_box
      paraphrases: ["what comes in the box", "does it come with a charger", "is there a case included", "what do I get with it"]
      answers: ["in the box there's {in_the_box}", "it comes with {in_the_box}", "you get {in_the_box}"]
    - id: ask_release
      paraphrases: ["is this the newest model", "when did it come out", "is this a new phone", "is a newer one coming"]
      answers: ["it came out {release}", "it was released {release}", "it's from {release}"]
    - id: ask_trade_in
      paraphrases: ["can I trade in my old phone", "do you take old phones", "is there a trade in offer", "what would I get for my old phone"]
      answers: ["we give {trade_in}", "you can get {trade_in}", "the trade in is {trade_in}"]
