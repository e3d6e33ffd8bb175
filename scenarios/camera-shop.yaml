# Scenario: simulated people in the camera shop of the reference study (the site sites/camera-shop.yaml):
# how customers and shopkeepers behave, what they say, how the speech recogniser errs.
# Only the simulator reads scenarios; every production command reads the site.
name: camera-shop
description: Camera shop of the reference study (door, service counter, Sony, Panasonic, Canon).
site: camera-shop   # a shipped site's name, or a site file's path relative to this file
behaviour:
  proactive_share: 0.5
  p_decline_help: 0.2
  p_wander: 0.25

asr: {correct: 0.53, minor: 0.30, nonsense: 0.17}

dialogue:
  greetings: ["hello welcome", "good afternoon welcome to our shop", "hi there welcome", "good morning", "hello how are you today"]
  offers_help: ["may I help you", "can I help you with anything", "are you looking for a camera", "let me know if you need any help", "is there anything I can help you with"]
  customer_declines: ["no thanks I'm just looking", "no thank you", "I'm fine thanks just browsing", "not right now thanks"]
  customer_accepts: ["yes please", "yes I'm looking for a camera", "sure I have some questions", "yes can you tell me about this one"]
  customer_calls: ["excuse me", "excuse me can you help me", "hello could you come here", "sorry can I ask something"]
  introductions: ["this is the {brand} {model}", "this one is the {model} from {brand}", "here we have the {brand} {model} it's very popular"]
  customer_farewells: ["thank you I'll think about it", "thanks for your help", "ok thank you goodbye", "I'll come back later thanks"]
  shopkeeper_farewells: ["thank you for coming", "have a nice day", "thanks please come again", "goodbye see you again"]
  intents:
    - id: ask_price
      paraphrases: ["how much is this", "how much does this camera cost", "what's the price of this one", "how much is it", "what does this one cost", "is this one expensive"]
      answers: ["it's {price}", "this one costs {price}", "the price is {price}"]
    - id: ask_colours
      paraphrases: ["what colours does it come in", "does it come in other colours", "which colours do you have", "is it available in red", "what colour options are there"]
      answers: ["it comes in {colours}", "we have it in {colours}", "you can get it in {colours}"]
    - id: ask_weight
      paraphrases: ["how heavy is it", "is it heavy", "how much does it weigh", "what's the weight of this camera", "is it light"]
      answers: ["it weighs {weight}", "it's {weight}", "about {weight} with the battery"]
    - id: ask_zoom
      paraphrases: ["how much zoom does it have", "what's the zoom on this one", "does it have a good zoom", "how far can it zoom", "is the zoom optical"]
      answers: ["it has {zoom}", "the zoom is {zoom}", "you get {zoom}"]
    - id: ask_battery
      paraphrases: ["how long does the battery last", "what's the battery life", "how many pictures can I take on one charge", "is the battery good", "does the battery last long"]
      answers: ["the battery gives {battery}", "you get {battery}", "it's rated for {battery}"]
    - id: ask_storage
      paraphrases: ["what kind of memory card does it use", "where are the pictures stored", "what storage does it take", "does it use SD cards", "what card do I need"]
      answers: ["it takes {storage}", "it uses {storage}", "you can use {storage}"]
    - id: ask_video
      paraphrases: ["can it shoot video", "does it record video", "how good is the video", "can I film with it", "does it do 4K"]
      answers: ["yes it records {video}", "it shoots {video}", "it can do {video}"]
    - id: ask_resolution
      paraphrases: ["how many megapixels is it", "what's the resolution", "how sharp are the pictures", "what's the image quality like", "how many pixels does it have"]
      answers: ["it has {resolution}", "the sensor is {resolution}", "it's {resolution}"]
    - id: ask_lens
      paraphrases: ["what lens does it have", "can I change the lens", "does it come with a lens", "tell me about the lens", "is the lens interchangeable"]
      answers: ["it has {lens}", "it comes with {lens}", "this model has {lens}"]
    - id: ask_size
      paraphrases: ["how big is it", "is it small", "will it fit in my pocket", "is it compact", "what size is it"]
      answers: ["it's {size}", "this one is {size}", "it's {size} so easy to carry"]
    - id: ask_low_light
      paraphrases: ["is it good in low light", "can I take pictures at night", "how does it do indoors", "is it good in the dark", "does it work well at night"]
      answers: ["in low light it's {low_light}", "it's {low_light} in the dark", "indoors it's {low_light}"]
    - id: ask_waterproof
      paraphrases: ["is it waterproof", "can I take it in the rain", "can I use it underwater", "is it water resistant", "what if it gets wet"]
      answers: ["it's {waterproof}", "this one is {waterproof}", "I'm afraid it's {waterproof}"]
    - id: ask_screen
      paraphrases: ["does the screen move", "can I flip the screen", "tell me about the screen", "can I take selfies with it", "does the screen tilt"]
      answers: ["it has {screen}", "the screen is {screen}", "there's {screen}"]
    - id: ask_wifi
      paraphrases: ["does it have wifi", "can I send pictures to my phone", "does it connect to my phone", "does it have bluetooth", "can I share photos wirelessly"]
      answers: ["it has {wifi}", "yes it connects with {wifi}", "you can use {wifi}"]
    - id: ask_viewfinder
      paraphrases: ["does it have a viewfinder", "can I look through it", "is there an eyepiece", "what kind of viewfinder does it have", "does it have an electronic viewfinder"]
      answers: ["it has {viewfinder}", "there's {viewfinder}", "it comes with {viewfinder}"]
    - id: ask_stabilisation
      paraphrases: ["does it have image stabilisation", "will my pictures be blurry", "does it stop camera shake", "is there stabilisation", "is it good for shaky hands"]
      answers: ["it has {stabilisation}", "there's {stabilisation}", "it uses {stabilisation}"]
    - id: ask_burst
      paraphrases: ["how fast can it shoot", "is it good for sports", "how many frames per second", "can it take fast pictures", "what's the burst speed"]
      answers: ["it shoots {burst}", "the burst is {burst}", "up to {burst}"]
    - id: ask_release
      paraphrases: ["is this a new model", "when did this come out", "is this the latest version", "how old is this model", "is there a newer one"]
      answers: ["it came out {release}", "this model was released {release}", "it's from {release}"]
    - id: ask_accessories
      paraphrases: ["what comes in the box", "does it come with a battery", "what's included", "do I get a charger", "what accessories come with it"]
      answers: ["in the box you get {accessories}", "it comes with {accessories}", "you get {accessories}"]
    - id: ask_charging
      paraphrases: ["how do I charge it", "can I charge it with USB", "does it need a charger", "how does the battery charge", "can I charge it in the car"]
      answers: ["it has {charging}", "it uses {charging}", "you charge it with {charging}"]
    - id: ask_recommendation
      paraphrases: ["who is this camera for", "is this good for beginners", "would you recommend this one", "is this a good camera for travel", "what's this camera good for"]
      answers: ["it's great for {audience}", "I'd recommend it for {audience}", "it's made for {audience}"]
    - id: ask_warranty
      paraphrases: ["does it have a warranty", "how long is the guarantee", "what if it breaks", "is there a warranty", "how long is it covered"]
      answers: ["it has a {warranty} warranty", "the warranty is {warranty}", "you're covered for {warranty}"]
    - id: ask_discount
      paraphrases: ["is there a discount", "is it on sale", "can you give me a better price", "any special offers", "is there a deal on this one"]
      answers: ["right now there's {discount}", "we have {discount}", "this week you get {discount}"]
    - id: ask_autofocus
      paraphrases: ["how good is the autofocus", "does it focus quickly", "is the focus fast", "does it track faces", "is it good at focusing"]
      answers: ["it has {autofocus}", "it uses {autofocus}", "there's {autofocus}"]
    - id: ask_touchscreen
      paraphrases: ["is it a touch screen", "can I touch the screen to focus", "does the screen respond to touch", "is there a touchscreen", "can I tap to take a picture"]
      answers: ["it has {touchscreen}", "this one has {touchscreen}", "there's {touchscreen}"]
    - id: ask_weather_sealing
      paraphrases: ["is it weather sealed", "can I use it in dust", "is it sealed against weather", "is it tough", "will it survive outdoors"]
      answers: ["it has {weather_sealing}", "there's {weather_sealing}", "this model has {weather_sealing}"]
    - id: ask_manual
      paraphrases: ["does it have manual controls", "can I set the shutter myself", "can I shoot in manual mode", "does it have full manual", "can I control the aperture"]
      answers: ["it has {manual_controls}", "you get {manual_controls}", "yes it has {manual_controls}"]
