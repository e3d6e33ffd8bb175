# Scenario: simulated people in the phone shop (the site sites/phone-shop.yaml):
# how customers and shopkeepers behave, what they say, how the speech recogniser errs.
# Only the simulator reads scenarios; every production command reads the site.
name: phone-shop
description: Long narrow phone shop (side door, service desk at the far end, four phones).
site: phone-shop   # a shipped site's name, or a site file's path relative to this file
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
