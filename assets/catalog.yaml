# vsgm-bench object catalog: every class the seven ALFRED task types need, in four room types.
#
# Read by vsgm_bench.envs.catalog. `vsgm-bench assets build` turns the geometry recipes into the
# meshes under meshes/ (committed; a test checks they equal a fresh build).
#
# Per class:
#   kind         object (pickupable), slice (a piece of a sliced object), furniture (static),
#                appliance (static or articulated, with state)
#   rooms        room types the class appears in (Kitchen, LivingRoom, Bedroom, Bathroom)
#   affordances  AI2-THOR's boolean properties that are true for the class, as this world implements
#                them (see docs/ASSETS.md for the few deliberate differences from AI2-THOR)
#   alfred       ALFRED's task roles (Heatable, Coolable, Cleanable, Toggleable, Sliceable)
#   mass         kilograms (free objects; furniture is fixed)
#   slices_into  [class, count] for sliceable objects
#   receptacle   rules: `type` surface|container, `holds` the classes that may be put in/on it,
#                `zones` boxes {link, min, max} in the link frame whose bottom face is a support
#                surface where put objects rest (inside the receptacle for containers)
#   light        for lamps: where the point light sits in the named link's frame
#   links        articulated and multi-link classes: name -> {parent, joint, parts}
#   parts        single-link classes: primitives in the object frame (origin = bottom centre,
#                z up, front = +x). Shapes and sizes are documented in envs/geometry.py.

version: 1

# The 23-d attribute vector of the VSGM paper (AI2-THOR's booleans, in ALFWorld's order).
attribute_order: [visible, receptacle, toggleable, isToggled, breakable, isBroken, canFillWithLiquid,
  isFilledWithLiquid, dirtyable, isDirty, canBeUsedUp, isUsedUp, cookable, isCooked,
  canChangeTempToHot, canChangeTempToCold, sliceable, isSliced, openable, isOpen, pickupable,
  isPickedUp, isMoving]

palette:   # RGBA base colours of the materials, by name
  white: [0.92, 0.92, 0.90, 1]
  offwhite: [0.85, 0.83, 0.78, 1]
  black: [0.08, 0.08, 0.09, 1]
  charcoal: [0.22, 0.22, 0.24, 1]
  grey: [0.55, 0.56, 0.58, 1]
  steel: [0.72, 0.74, 0.77, 1]
  chrome: [0.85, 0.87, 0.9, 1]
  red: [0.78, 0.08, 0.07, 1]
  tomato: [0.93, 0.22, 0.12, 1]
  green: [0.25, 0.6, 0.18, 1]
  leaf: [0.45, 0.75, 0.25, 1]
  darkgreen: [0.1, 0.35, 0.15, 1]
  bottle: [0.12, 0.35, 0.18, 1]
  brown: [0.45, 0.28, 0.12, 1]
  stem: [0.35, 0.22, 0.1, 1]
  potato: [0.72, 0.55, 0.32, 1]
  crust: [0.7, 0.45, 0.18, 1]
  crumb: [0.95, 0.86, 0.65, 1]
  flesh: [0.97, 0.93, 0.75, 1]
  yolk: [0.98, 0.75, 0.1, 1]
  egg: [0.96, 0.92, 0.84, 1]
  wood: [0.62, 0.43, 0.25, 1]
  darkwood: [0.36, 0.23, 0.13, 1]
  lightwood: [0.8, 0.66, 0.46, 1]
  granite: [0.4, 0.4, 0.42, 1]
  marble: [0.88, 0.88, 0.86, 1]
  cream: [0.93, 0.88, 0.74, 1]
  yellow: [0.95, 0.8, 0.12, 1]
  orange: [0.95, 0.5, 0.1, 1]
  blue: [0.12, 0.3, 0.75, 1]
  navy: [0.1, 0.14, 0.35, 1]
  teal: [0.1, 0.55, 0.55, 1]
  purple: [0.45, 0.2, 0.6, 1]
  pink: [0.9, 0.55, 0.65, 1]
  fabric: [0.3, 0.42, 0.6, 1]
  beige: [0.78, 0.7, 0.56, 1]
  linen: [0.9, 0.9, 0.95, 1]
  cardboard: [0.7, 0.55, 0.35, 1]
  paper: [0.97, 0.97, 0.95, 1]
  newsprint: [0.75, 0.75, 0.72, 1]
  glass: [0.7, 0.85, 0.92, 0.55]
  screen: [0.05, 0.1, 0.18, 1]
  gold: [0.85, 0.68, 0.25, 1]
  wax: [0.97, 0.95, 0.88, 1]
  flame: [1.0, 0.7, 0.2, 1]
  bulb: [1.0, 0.95, 0.75, 1]
  shade: [0.95, 0.9, 0.78, 1]
  coil: [0.6, 0.1, 0.05, 1]
  stain: [0.4, 0.3, 0.15, 1]

# Material changes that make an object state visible (applied by the world at run time).
state_materials:
  dirty: {role: stain, visible_color: stain}      # stain parts show only while isDirty
  lamp_on: {role: bulb, emission: [6.0, 5.5, 4.0, 1]}
  cooked: {tint: [0.55, 0.35, 0.2, 1]}
  faucet_on: {role: water}                        # the water stream shows only while a faucet runs

classes:
  # ------------------------------------------------------------------ food
  Apple:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable]
    alfred: [Heatable, Coolable, Cleanable, Sliceable]
    mass: 0.18
    slices_into: [AppleSliced, 4]
    parts:
      - {shape: revolve, color: red, profile: [[0.012, 0.0], [0.03, 0.006], [0.041, 0.025], [0.042, 0.045], [0.034, 0.068], [0.018, 0.078], [0.006, 0.074]]}
      - {shape: cylinder, size: [0.003, 0.02], at: [0, 0, 0.08], rpy: [12, 0, 0], color: stem, collide: false}
      - {shape: sphere, size: [0.012, 0.005, 0.002], at: [0.009, 0, 0.084], rpy: [0, -25, 0], color: leaf, collide: false}
  AppleSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.04
    parts:
      - {shape: cylinder, size: [0.038, 0.016], at: [0, 0, 0.008], color: flesh}
      - {shape: tube, size: [0.04, 0.037, 0.016], at: [0, 0, 0.008], color: red, collide: false}
  Tomato:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable]
    alfred: [Heatable, Coolable, Cleanable, Sliceable]
    mass: 0.12
    slices_into: [TomatoSliced, 4]
    parts:
      - {shape: sphere, size: [0.04, 0.04, 0.032], at: [0, 0, 0.032], color: tomato}
      - {shape: cylinder, size: [0.012, 0.004], at: [0, 0, 0.064], color: darkgreen, collide: false}
      - {shape: box, size: [0.03, 0.004, 0.002], at: [0, 0, 0.064], color: darkgreen, collide: false}
      - {shape: box, size: [0.004, 0.03, 0.002], at: [0, 0, 0.064], color: darkgreen, collide: false}
  TomatoSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.03
    parts:
      - {shape: cylinder, size: [0.036, 0.012], at: [0, 0, 0.006], color: tomato}
      - {shape: cylinder, size: [0.024, 0.0125], at: [0, 0, 0.006], color: pink, collide: false}
  Potato:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable, cookable]
    alfred: [Heatable, Coolable, Cleanable, Sliceable]
    mass: 0.2
    slices_into: [PotatoSliced, 4]
    parts:
      - {shape: sphere, size: [0.06, 0.038, 0.032], at: [0, 0, 0.032], color: potato}
      - {shape: sphere, size: [0.006], at: [0.03, 0.02, 0.05], color: brown, collide: false}
      - {shape: sphere, size: [0.005], at: [-0.025, -0.018, 0.054], color: brown, collide: false}
  PotatoSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable, cookable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.04
    parts:
      - {shape: sphere, size: [0.05, 0.033, 0.007], at: [0, 0, 0.007], color: crumb}
  Bread:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable]
    alfred: [Heatable, Coolable, Sliceable]
    mass: 0.4
    slices_into: [BreadSliced, 5]
    parts:
      - {shape: box, size: [0.12, 0.24, 0.07], at: [0, 0, 0.035], color: crust}
      - {shape: capsule, size: [0.06, 0.2], at: [0, 0, 0.07], rpy: [90, 0, 0], color: crust}
  BreadSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable, cookable]
    alfred: [Heatable, Coolable]
    mass: 0.05
    parts:
      - {shape: box, size: [0.11, 0.018, 0.07], at: [0, 0, 0.035], color: crumb}
      - {shape: cylinder, size: [0.056, 0.018], at: [0, 0, 0.072], rpy: [90, 0, 0], color: crust}
  Lettuce:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable]
    alfred: [Coolable, Cleanable, Sliceable]
    mass: 0.5
    slices_into: [LettuceSliced, 4]
    parts:
      - {shape: sphere, size: [0.07, 0.07, 0.065], at: [0, 0, 0.065], color: leaf}
      - {shape: sphere, size: [0.05, 0.072, 0.06], at: [0.035, 0, 0.07], rpy: [0, 20, 0], color: green, collide: false}
      - {shape: sphere, size: [0.072, 0.05, 0.06], at: [0, -0.035, 0.07], rpy: [20, 0, 0], color: green, collide: false}
  LettuceSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Coolable, Cleanable]
    mass: 0.08
    parts:
      - {shape: sphere, size: [0.065, 0.065, 0.012], at: [0, 0, 0.012], color: leaf}
      - {shape: cylinder, size: [0.03, 0.025], at: [0, 0, 0.0125], color: flesh, collide: false}
  Egg:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, sliceable, breakable, cookable]
    alfred: [Heatable, Coolable, Cleanable, Sliceable]
    mass: 0.06
    slices_into: [EggSliced, 2]
    parts:
      - {shape: revolve, color: egg, profile: [[0.008, 0.0], [0.02, 0.006], [0.024, 0.02], [0.022, 0.038], [0.014, 0.052], [0.004, 0.057]]}
  EggSliced:
    kind: slice
    rooms: [Kitchen]
    affordances: [pickupable, cookable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.03
    parts:
      - {shape: revolve, color: egg, profile: [[0.016, 0.0], [0.022, 0.008], [0.024, 0.016]]}
      - {shape: cylinder, size: [0.011, 0.002], at: [0, 0, 0.0165], color: yolk, collide: false}

  # ------------------------------------------------------------------ kitchenware
  Mug:
    kind: object
    rooms: [Kitchen, LivingRoom, Bedroom]
    affordances: [pickupable, receptacle, breakable, canFillWithLiquid, dirtyable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.3
    receptacle:
      type: container
      holds: [ButterKnife, Fork, Knife, Pen, Pencil, Spoon, KeyChain, Watch]
      zones: [{link: body, min: [-0.03, -0.03, 0.008], max: [0.03, 0.03, 0.2]}]
    parts:
      - {shape: revolve, size: [0.006], hollow: true, color: blue, profile: [[0.04, 0.0], [0.041, 0.05], [0.042, 0.1]]}
      - {shape: torus, size: [0.028, 0.007], at: [0.046, 0, 0.052], rpy: [90, 0, 0], color: blue}
      - {shape: cylinder, size: [0.034, 0.002], at: [0, 0, 0.007], color: stain, role: stain}
      - {shape: tube, size: [0.0425, 0.0405, 0.025], at: [0, 0, 0.03], color: stain, role: stain}
  Cup:
    kind: object
    rooms: [Kitchen, Bathroom]
    affordances: [pickupable, receptacle, breakable, canFillWithLiquid, dirtyable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.2
    receptacle:
      type: container
      holds: [ButterKnife, Fork, Spoon]
      zones: [{link: body, min: [-0.025, -0.025, 0.008], max: [0.025, 0.025, 0.2]}]
    parts:
      - {shape: revolve, size: [0.005], hollow: true, color: glass, profile: [[0.03, 0.0], [0.036, 0.06], [0.042, 0.12]]}
      - {shape: cylinder, size: [0.028, 0.002], at: [0, 0, 0.006], color: stain, role: stain}
      - {shape: tube, size: [0.0395, 0.0375, 0.02], at: [0, 0, 0.08], color: stain, role: stain}
  Bowl:
    kind: object
    rooms: [Kitchen, LivingRoom, Bedroom]
    affordances: [pickupable, receptacle, breakable, canFillWithLiquid, dirtyable]
    alfred: [Coolable, Cleanable]
    mass: 0.35
    receptacle:
      type: container
      holds: [Apple, AppleSliced, ButterKnife, DishSponge, Egg, Fork, Knife, Lettuce, LettuceSliced, Potato, PotatoSliced, Spatula, Spoon, Tomato, TomatoSliced, Candle, CD, CellPhone, Cloth, CreditCard, KeyChain, Mug, Pen, Pencil, RemoteControl, Watch]
      zones: [{link: body, min: [-0.045, -0.045, 0.008], max: [0.045, 0.045, 0.2]}]
    parts:
      - {shape: revolve, size: [0.006], hollow: true, color: white, profile: [[0.04, 0.0], [0.065, 0.03], [0.08, 0.07]]}
      - {shape: cylinder, size: [0.05, 0.002], at: [0, 0, 0.007], color: stain, role: stain}
  Plate:
    kind: object
    rooms: [Kitchen, LivingRoom]
    affordances: [pickupable, receptacle, breakable, dirtyable]
    alfred: [Heatable, Coolable, Cleanable]
    mass: 0.4
    receptacle:
      type: surface
      holds: [Apple, AppleSliced, ButterKnife, DishSponge, Egg, Fork, Knife, Lettuce, LettuceSliced, Mug, Potato, PotatoSliced, Spatula, Spoon, Tomato, TomatoSliced, AlarmClock, Book, Candle, CD, CellPhone, Cloth, CreditCard, KeyChain, Pen, Pencil, TissueBox, Watch]
      zones: [{link: body, min: [-0.07, -0.07, 0.006], max: [0.07, 0.07, 0.25]}]
    parts:
      - {shape: revolve, size: [0.006], hollow: true, color: white, profile: [[0.08, 0.0], [0.1, 0.012], [0.12, 0.022]]}
      - {shape: cylinder, size: [0.06, 0.002], at: [0, 0, 0.007], color: stain, role: stain}
  Pan:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, receptacle, dirtyable]
    alfred: [Coolable, Cleanable]
    mass: 1.0
    receptacle:
      type: container
      holds: [Apple, AppleSliced, ButterKnife, DishSponge, Egg, Fork, Knife, Lettuce, LettuceSliced, Potato, PotatoSliced, Spatula, Spoon, Tomato, TomatoSliced]
      zones: [{link: body, min: [-0.08, -0.08, 0.006], max: [0.08, 0.08, 0.25]}]
    parts:
      - {shape: revolve, size: [0.006], hollow: true, color: charcoal, profile: [[0.1, 0.0], [0.11, 0.02], [0.115, 0.045]]}
      - {shape: cylinder, size: [0.012, 0.2], at: [0.21, 0, 0.04], rpy: [0, 80, 0], color: black}
      - {shape: cylinder, size: [0.07, 0.002], at: [0, 0, 0.007], color: stain, role: stain}
  Pot:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, receptacle, canFillWithLiquid, dirtyable]
    alfred: [Coolable, Cleanable]
    mass: 1.2
    receptacle:
      type: container
      holds: [Apple, AppleSliced, ButterKnife, DishSponge, Egg, Fork, Knife, Lettuce, LettuceSliced, Potato, PotatoSliced, Spatula, Spoon, Tomato, TomatoSliced]
      zones: [{link: body, min: [-0.07, -0.07, 0.008], max: [0.07, 0.07, 0.3]}]
    parts:
      - {shape: revolve, size: [0.007], hollow: true, color: steel, profile: [[0.1, 0.0], [0.1, 0.07], [0.1, 0.14]]}
      - {shape: box, size: [0.05, 0.02, 0.012], at: [0.12, 0, 0.12], color: black}
      - {shape: box, size: [0.05, 0.02, 0.012], at: [-0.12, 0, 0.12], color: black}
      - {shape: cylinder, size: [0.08, 0.002], at: [0, 0, 0.009], color: stain, role: stain}
  Kettle:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, canFillWithLiquid, dirtyable]
    alfred: [Cleanable]
    mass: 0.9
    parts:
      - {shape: revolve, color: steel, profile: [[0.09, 0.0], [0.095, 0.05], [0.085, 0.12], [0.05, 0.16], [0.03, 0.17]]}
      - {shape: sphere, size: [0.015], at: [0, 0, 0.172], color: black, collide: false}
      - {shape: torus, size: [0.06, 0.01], at: [-0.02, 0, 0.17], rpy: [90, 0, 0], color: black}
      - {shape: cylinder, size: [0.012, 0.12], at: [0.12, 0, 0.1], rpy: [0, 50, 0], color: steel}
      - {shape: sphere, size: [0.05, 0.05, 0.01], at: [0.05, 0, 0.1], color: stain, role: stain}
  Knife:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.1
    parts:
      - {shape: box, size: [0.18, 0.03, 0.004], at: [0.09, 0, 0.01], color: chrome}
      - {shape: box, size: [0.11, 0.024, 0.02], at: [-0.055, 0, 0.01], color: black}
  ButterKnife:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.05
    parts:
      - {shape: box, size: [0.11, 0.018, 0.003], at: [0.055, 0, 0.0015], color: chrome}
      - {shape: cylinder, size: [0.009, 0.003], at: [0.11, 0, 0.0015], color: chrome}
      - {shape: box, size: [0.1, 0.016, 0.01], at: [-0.05, 0, 0.005], color: chrome}
  Spoon:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.04
    parts:
      - {shape: box, size: [0.13, 0.012, 0.006], at: [-0.04, 0, 0.006], color: steel}
      - {shape: sphere, size: [0.03, 0.02, 0.008], at: [0.05, 0, 0.008], color: steel}
  Fork:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.04
    parts:
      - {shape: box, size: [0.13, 0.012, 0.006], at: [-0.04, 0, 0.003], color: steel}
      - {shape: box, size: [0.02, 0.026, 0.006], at: [0.035, 0, 0.003], color: steel}
      - {shape: box, size: [0.04, 0.004, 0.004], at: [0.065, -0.011, 0.003], color: steel, collide: false}
      - {shape: box, size: [0.04, 0.004, 0.004], at: [0.065, -0.004, 0.003], color: steel, collide: false}
      - {shape: box, size: [0.04, 0.004, 0.004], at: [0.065, 0.004, 0.003], color: steel, collide: false}
      - {shape: box, size: [0.04, 0.004, 0.004], at: [0.065, 0.011, 0.003], color: steel, collide: false}
  Spatula:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.08
    parts:
      - {shape: box, size: [0.18, 0.02, 0.012], at: [-0.06, 0, 0.006], color: black}
      - {shape: box, size: [0.09, 0.07, 0.004], at: [0.075, 0, 0.002], color: charcoal}
  DishSponge:
    kind: object
    rooms: [Kitchen, Bathroom]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.02
    parts:
      - {shape: box, size: [0.1, 0.065, 0.025], at: [0, 0, 0.0125], color: yellow}
      - {shape: box, size: [0.1, 0.065, 0.01], at: [0, 0, 0.03], color: darkgreen}
  SaltShaker:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    mass: 0.1
    parts:
      - {shape: cylinder, size: [0.02, 0.07], at: [0, 0, 0.035], color: glass}
      - {shape: cylinder, size: [0.018, 0.068], at: [0, 0, 0.035], color: white, collide: false}
      - {shape: revolve, color: chrome, profile: [[0.021, 0.07], [0.021, 0.085], [0.012, 0.095]]}
  PepperShaker:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable]
    mass: 0.1
    parts:
      - {shape: cylinder, size: [0.02, 0.07], at: [0, 0, 0.035], color: glass}
      - {shape: cylinder, size: [0.018, 0.068], at: [0, 0, 0.035], color: charcoal, collide: false}
      - {shape: revolve, color: black, profile: [[0.021, 0.07], [0.021, 0.085], [0.012, 0.095]]}
  WineBottle:
    kind: object
    rooms: [Kitchen]
    affordances: [pickupable, breakable, canFillWithLiquid]
    alfred: [Coolable]
    mass: 1.2
    parts:
      - {shape: revolve, color: bottle, profile: [[0.036, 0.0], [0.037, 0.2], [0.03, 0.23], [0.014, 0.26], [0.013, 0.3]]}
      - {shape: cylinder, size: [0.014, 0.03], at: [0, 0, 0.29], color: red, collide: false}
      - {shape: tube, size: [0.0375, 0.0365, 0.08], at: [0, 0, 0.1], color: cream, collide: false}

  # ------------------------------------------------------------------ household small objects
  SoapBar:
    kind: object
    rooms: [Bathroom]
    affordances: [pickupable]
    alfred: [Cleanable]
    mass: 0.1
    parts:
      - {shape: sphere, size: [0.045, 0.03, 0.014], at: [0, 0, 0.014], color: pink}
  Cloth:
    kind: object
    rooms: [Bathroom, Bedroom, Kitchen]
    affordances: [pickupable, dirtyable]
    alfred: [Cleanable]
    mass: 0.1
    parts:
      - {shape: box, size: [0.2, 0.16, 0.02], at: [0, 0, 0.01], color: teal}
      - {shape: box, size: [0.2, 0.01, 0.024], at: [0, 0.08, 0.012], color: navy, collide: false}
      - {shape: box, size: [0.06, 0.05, 0.002], at: [0.03, -0.02, 0.0205], color: stain, role: stain}
  Towel:
    kind: object
    rooms: [Bathroom]
    affordances: [pickupable]
    mass: 0.3
    parts:
      - {shape: box, size: [0.3, 0.22, 0.05], at: [0, 0, 0.025], color: linen}
      - {shape: box, size: [0.3, 0.02, 0.052], at: [0, 0.09, 0.026], color: blue, collide: false}
  ToiletPaper:
    kind: object
    rooms: [Bathroom]
    affordances: [pickupable, canBeUsedUp]
    mass: 0.1
    parts:
      - {shape: tube, size: [0.055, 0.02, 0.1], at: [0, 0, 0.05], color: paper, hollow: false}
      - {shape: tube, size: [0.02, 0.017, 0.101], at: [0, 0, 0.05], color: cardboard, collide: false}
  SprayBottle:
    kind: object
    rooms: [Bathroom]
    affordances: [pickupable]
    mass: 0.5
    parts:
      - {shape: revolve, color: teal, profile: [[0.04, 0.0], [0.04, 0.16], [0.02, 0.19], [0.015, 0.2]]}
      - {shape: box, size: [0.07, 0.03, 0.04], at: [0.015, 0, 0.22], color: white}
      - {shape: cylinder, size: [0.005, 0.03], at: [0.06, 0, 0.225], rpy: [0, 90, 0], color: black, collide: false}
  TissueBox:
    kind: object
    rooms: [LivingRoom, Bedroom, Bathroom]
    affordances: [pickupable, canBeUsedUp]
    mass: 0.15
    parts:
      - {shape: box, size: [0.12, 0.22, 0.1], at: [0, 0, 0.05], color: purple}
      - {shape: sphere, size: [0.03, 0.05, 0.03], at: [0, 0, 0.1], color: paper, collide: false}
  Candle:
    kind: object
    rooms: [LivingRoom, Bathroom]
    affordances: [pickupable]
    mass: 0.15
    parts:
      - {shape: cylinder, size: [0.03, 0.12], at: [0, 0, 0.06], color: wax}
      - {shape: cylinder, size: [0.002, 0.012], at: [0, 0, 0.126], color: black, collide: false}
      - {shape: sphere, size: [0.006, 0.006, 0.012], at: [0, 0, 0.138], color: flame, collide: false}
  Vase:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable, breakable]
    mass: 0.8
    parts:
      - {shape: revolve, color: teal, profile: [[0.04, 0.0], [0.07, 0.06], [0.065, 0.12], [0.03, 0.2], [0.045, 0.25]]}
  Statue:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable, breakable]
    mass: 1.0
    parts:
      - {shape: box, size: [0.09, 0.09, 0.03], at: [0, 0, 0.015], color: darkwood}
      - {shape: capsule, size: [0.025, 0.1], at: [0, 0, 0.1], color: gold}
      - {shape: sphere, size: [0.022], at: [0, 0, 0.2], color: gold}
  Book:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.6
    parts:
      - {shape: box, size: [0.22, 0.16, 0.035], at: [0, 0, 0.0175], color: red}
      - {shape: box, size: [0.21, 0.155, 0.029], at: [0.006, 0, 0.0175], color: paper, collide: false}
      - {shape: box, size: [0.222, 0.004, 0.035], at: [0, -0.079, 0.0175], color: navy, collide: false}
  Newspaper:
    kind: object
    rooms: [LivingRoom]
    affordances: [pickupable]
    mass: 0.2
    parts:
      - {shape: box, size: [0.3, 0.22, 0.012], at: [0, 0, 0.006], color: newsprint}
      - {shape: box, size: [0.05, 0.18, 0.001], at: [0.11, 0, 0.0125], color: black, collide: false}
  CellPhone:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable, breakable]
    mass: 0.18
    parts:
      - {shape: box, size: [0.15, 0.075, 0.01], at: [0, 0, 0.005], color: black}
      - {shape: box, size: [0.13, 0.065, 0.001], at: [0, 0, 0.0105], color: screen, collide: false}
  CreditCard:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.01
    parts:
      - {shape: box, size: [0.086, 0.054, 0.004], at: [0, 0, 0.002], color: gold}
      - {shape: box, size: [0.086, 0.01, 0.0005], at: [0, 0.015, 0.0042], color: black, collide: false}
  KeyChain:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.05
    parts:
      - {shape: torus, size: [0.018, 0.003], at: [0, 0, 0.003], color: chrome}
      - {shape: box, size: [0.05, 0.016, 0.004], at: [0.04, 0, 0.003], color: gold}
      - {shape: box, size: [0.04, 0.014, 0.004], at: [-0.034, 0.012, 0.003], rpy: [0, 0, 30], color: steel}
  Pencil:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.01
    parts:
      - {shape: cylinder, size: [0.0046, 0.16], at: [0, 0, 0.004], rpy: [0, 90, 0], sections: 6, color: yellow}
      - {shape: cone, size: [0.004, 0.018], at: [0.08, 0, 0.004], rpy: [0, 90, 0], sections: 6, color: crumb, collide: false}
      - {shape: cylinder, size: [0.0048, 0.012], at: [-0.084, 0, 0.004], rpy: [0, 90, 0], sections: 6, color: pink, collide: false}
  Pen:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.015
    parts:
      - {shape: cylinder, size: [0.0058, 0.14], at: [0, 0, 0.005], rpy: [0, 90, 0], sections: 6, color: blue}
      - {shape: cone, size: [0.005, 0.015], at: [0.07, 0, 0.005], rpy: [0, 90, 0], sections: 6, color: chrome, collide: false}
      - {shape: box, size: [0.05, 0.003, 0.004], at: [-0.04, 0, 0.011], color: chrome, collide: false}
  RemoteControl:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.15
    parts:
      - {shape: box, size: [0.18, 0.05, 0.022], at: [0, 0, 0.011], color: black}
      - {shape: cylinder, size: [0.007, 0.004], at: [0.06, 0, 0.023], color: red, collide: false}
      - {shape: box, size: [0.07, 0.03, 0.003], at: [-0.01, 0, 0.023], color: grey, collide: false}
  Watch:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.08
    parts:
      - {shape: torus, size: [0.03, 0.006], at: [0, 0, 0.006], color: brown}
      - {shape: cylinder, size: [0.02, 0.012], at: [0.03, 0, 0.008], color: chrome}
      - {shape: cylinder, size: [0.017, 0.0125], at: [0.03, 0, 0.0085], color: white, collide: false}
  AlarmClock:
    kind: object
    rooms: [Bedroom]
    affordances: [pickupable]
    mass: 0.4
    parts:
      - {shape: cylinder, size: [0.055, 0.05], at: [0, 0, 0.065], rpy: [0, 90, 0], color: red}
      - {shape: cylinder, size: [0.046, 0.002], at: [0.026, 0, 0.065], rpy: [0, 90, 0], color: white, collide: false}
      - {shape: sphere, size: [0.018], at: [0, 0.035, 0.12], color: chrome, collide: false}
      - {shape: sphere, size: [0.018], at: [0, -0.035, 0.12], color: chrome, collide: false}
      - {shape: box, size: [0.03, 0.07, 0.012], at: [0, 0, 0.006], color: black}
  CD:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.02
    parts:
      - {shape: tube, size: [0.06, 0.0075, 0.002], at: [0, 0, 0.001], color: chrome, hollow: false}
      - {shape: tube, size: [0.058, 0.02, 0.0005], at: [0, 0, 0.0022], color: purple, collide: false, hollow: false}
  Laptop:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable, breakable]
    mass: 1.6
    parts:
      - {shape: box, size: [0.23, 0.33, 0.018], at: [0, 0, 0.009], color: grey}
      - {shape: box, size: [0.12, 0.28, 0.001], at: [0.03, 0, 0.0185], color: charcoal, collide: false}
      - {shape: box, size: [0.012, 0.33, 0.22], at: [-0.13, 0, 0.12], rpy: [0, -12, 0], color: grey}
      - {shape: box, size: [0.002, 0.3, 0.19], at: [-0.123, 0, 0.122], rpy: [0, -12, 0], color: screen, collide: false}
  Pillow:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable]
    mass: 0.5
    parts:
      - {shape: sphere, size: [0.2, 0.28, 0.06], at: [0, 0, 0.06], color: linen}
  Box:
    kind: object
    rooms: [LivingRoom, Bedroom]
    affordances: [pickupable, receptacle]
    mass: 0.5
    receptacle:
      type: container
      holds: [AlarmClock, Book, Candle, CD, CellPhone, Cloth, CreditCard, DishSponge, KeyChain, Mug, Pen, Pencil, RemoteControl, Statue, TissueBox, Vase, Watch]
      zones: [{link: body, min: [-0.15, -0.19, 0.006], max: [0.15, 0.19, 0.35]}]
    parts:
      - {shape: box, size: [0.34, 0.42, 0.006], at: [0, 0, 0.003], color: cardboard}
      - {shape: box, size: [0.006, 0.42, 0.2], at: [0.167, 0, 0.1], color: cardboard}
      - {shape: box, size: [0.006, 0.42, 0.2], at: [-0.167, 0, 0.1], color: cardboard}
      - {shape: box, size: [0.34, 0.006, 0.2], at: [0, 0.207, 0.1], color: cardboard}
      - {shape: box, size: [0.34, 0.006, 0.2], at: [0, -0.207, 0.1], color: cardboard}
      - {shape: box, size: [0.006, 0.3, 0.12], at: [0.19, 0, 0.17], rpy: [0, -35, 0], color: cardboard, collide: false}

  # ------------------------------------------------------------------ furniture (static)
  CounterTop:
    kind: furniture
    rooms: [Kitchen, Bathroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Apple, AppleSliced, Book, Bowl, Box, Bread, BreadSliced, ButterKnife, Candle, CD, CellPhone, Cloth, CreditCard, Cup, DishSponge, Egg, EggSliced, Fork, Kettle, KeyChain, Knife, Laptop, Lettuce, LettuceSliced, Mug, Newspaper, Pan, Pen, Pencil, PepperShaker, Plate, Pot, Potato, PotatoSliced, RemoteControl, SaltShaker, SoapBar, Spatula, Spoon, SprayBottle, Statue, TissueBox, ToiletPaper, Tomato, TomatoSliced, Towel, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.26, -0.56, 0.9], max: [0.26, 0.56, 1.35]}]
    parts:
      - {shape: box, size: [0.55, 1.18, 0.82], at: [-0.02, 0, 0.44], color: offwhite}
      - {shape: box, size: [0.5, 1.16, 0.08], at: [-0.04, 0, 0.04], color: charcoal}
      - {shape: box, size: [0.6, 1.2, 0.04], at: [0, 0, 0.88], color: granite}
      - {shape: box, size: [0.01, 0.02, 0.2], at: [0.255, -0.3, 0.62], color: chrome}
      - {shape: box, size: [0.01, 0.02, 0.2], at: [0.255, 0.3, 0.62], color: chrome}
      - {shape: box, size: [0.005, 0.004, 0.7], at: [0.253, 0, 0.46], color: grey, collide: false}
  DiningTable:
    kind: furniture
    rooms: [Kitchen, LivingRoom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Apple, AppleSliced, Book, Bowl, Box, Bread, BreadSliced, ButterKnife, Candle, CD, CellPhone, Cloth, CreditCard, Cup, DishSponge, Egg, EggSliced, Fork, Kettle, KeyChain, Knife, Laptop, Lettuce, LettuceSliced, Mug, Newspaper, Pan, Pen, Pencil, PepperShaker, Plate, Pot, Potato, PotatoSliced, RemoteControl, SaltShaker, SoapBar, Spatula, Spoon, SprayBottle, Statue, TissueBox, ToiletPaper, Tomato, TomatoSliced, Towel, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.42, -0.67, 0.76], max: [0.42, 0.67, 1.2]}]
    parts:
      - {shape: box, size: [0.9, 1.4, 0.04], at: [0, 0, 0.74], color: wood}
      - {shape: box, size: [0.06, 0.06, 0.72], at: [0.39, 0.64, 0.36], color: darkwood}
      - {shape: box, size: [0.06, 0.06, 0.72], at: [-0.39, 0.64, 0.36], color: darkwood}
      - {shape: box, size: [0.06, 0.06, 0.72], at: [0.39, -0.64, 0.36], color: darkwood}
      - {shape: box, size: [0.06, 0.06, 0.72], at: [-0.39, -0.64, 0.36], color: darkwood}
  CoffeeTable:
    kind: furniture
    rooms: [LivingRoom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Apple, Book, Bowl, Box, Candle, CD, CellPhone, Cloth, CreditCard, Cup, KeyChain, Laptop, Mug, Newspaper, Pen, Pencil, Plate, RemoteControl, Statue, TissueBox, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.27, -0.47, 0.45], max: [0.27, 0.47, 0.9]}]
    parts:
      - {shape: box, size: [0.6, 1.0, 0.04], at: [0, 0, 0.43], color: lightwood}
      - {shape: box, size: [0.56, 0.96, 0.02], at: [0, 0, 0.12], color: lightwood}
      - {shape: cylinder, size: [0.025, 0.41], at: [0.25, 0.44, 0.205], color: black}
      - {shape: cylinder, size: [0.025, 0.41], at: [-0.25, 0.44, 0.205], color: black}
      - {shape: cylinder, size: [0.025, 0.41], at: [0.25, -0.44, 0.205], color: black}
      - {shape: cylinder, size: [0.025, 0.41], at: [-0.25, -0.44, 0.205], color: black}
  SideTable:
    kind: furniture
    rooms: [LivingRoom, Bedroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Apple, Book, Bowl, Box, Candle, CD, CellPhone, Cloth, CreditCard, Cup, KeyChain, Laptop, Mug, Newspaper, Pen, Pencil, Plate, RemoteControl, Statue, TissueBox, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.2, -0.2, 0.62], max: [0.2, 0.2, 1.0]}]
    parts:
      - {shape: box, size: [0.48, 0.48, 0.04], at: [0, 0, 0.6], color: darkwood}
      - {shape: box, size: [0.44, 0.44, 0.02], at: [0, 0, 0.25], color: darkwood}
      - {shape: box, size: [0.04, 0.04, 0.58], at: [0.2, 0.2, 0.29], color: darkwood}
      - {shape: box, size: [0.04, 0.04, 0.58], at: [-0.2, 0.2, 0.29], color: darkwood}
      - {shape: box, size: [0.04, 0.04, 0.58], at: [0.2, -0.2, 0.29], color: darkwood}
      - {shape: box, size: [0.04, 0.04, 0.58], at: [-0.2, -0.2, 0.29], color: darkwood}
  Desk:
    kind: furniture
    rooms: [Bedroom, LivingRoom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Book, Bowl, Box, Candle, CD, CellPhone, Cloth, CreditCard, Cup, KeyChain, Laptop, Mug, Newspaper, Pen, Pencil, Plate, RemoteControl, SprayBottle, Statue, TissueBox, ToiletPaper, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.27, -0.57, 0.76], max: [0.27, 0.57, 1.2]}]
    parts:
      - {shape: box, size: [0.6, 1.2, 0.04], at: [0, 0, 0.74], color: lightwood}
      - {shape: box, size: [0.56, 0.04, 0.72], at: [0, 0.58, 0.36], color: white}
      - {shape: box, size: [0.56, 0.4, 0.72], at: [0, -0.4, 0.36], color: white}
      - {shape: box, size: [0.01, 0.36, 0.2], at: [0.28, -0.4, 0.58], color: lightwood, collide: false}
      - {shape: box, size: [0.01, 0.36, 0.2], at: [0.28, -0.4, 0.34], color: lightwood, collide: false}
      - {shape: box, size: [0.02, 1.1, 0.3], at: [-0.27, 0, 0.55], color: white}
  Dresser:
    kind: furniture
    rooms: [Bedroom, LivingRoom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Book, Bowl, Box, Candle, CD, CellPhone, Cloth, CreditCard, Cup, KeyChain, Laptop, Mug, Newspaper, Pen, Pencil, Plate, RemoteControl, SprayBottle, Statue, TissueBox, ToiletPaper, Vase, Watch, WineBottle]
      zones: [{link: body, min: [-0.22, -0.47, 0.88], max: [0.22, 0.47, 1.3]}]
    parts:
      - {shape: box, size: [0.5, 1.0, 0.78], at: [0, 0, 0.45], color: wood}
      - {shape: box, size: [0.52, 1.02, 0.04], at: [0, 0, 0.86], color: darkwood}
      - {shape: box, size: [0.4, 0.9, 0.06], at: [0, 0, 0.03], color: darkwood}
      - {shape: box, size: [0.01, 0.94, 0.22], at: [0.25, 0, 0.7], color: lightwood, collide: false}
      - {shape: box, size: [0.01, 0.94, 0.22], at: [0.25, 0, 0.46], color: lightwood, collide: false}
      - {shape: box, size: [0.01, 0.94, 0.22], at: [0.25, 0, 0.22], color: lightwood, collide: false}
      - {shape: box, size: [0.02, 0.12, 0.02], at: [0.26, 0, 0.7], color: gold, collide: false}
      - {shape: box, size: [0.02, 0.12, 0.02], at: [0.26, 0, 0.46], color: gold, collide: false}
      - {shape: box, size: [0.02, 0.12, 0.02], at: [0.26, 0, 0.22], color: gold, collide: false}
  Shelf:
    kind: furniture
    rooms: [LivingRoom, Bedroom, Bathroom, Kitchen]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [AlarmClock, Book, Bowl, Box, Candle, CD, CellPhone, Cloth, CreditCard, Cup, DishSponge, Kettle, KeyChain, Mug, Newspaper, Pen, Pencil, PepperShaker, Plate, Pot, RemoteControl, SaltShaker, SoapBar, SprayBottle, Statue, TissueBox, ToiletPaper, Vase, Watch, WineBottle, Towel]
      zones:
        - {link: body, min: [-0.14, -0.36, 0.07], max: [0.14, 0.36, 0.38]}
        - {link: body, min: [-0.14, -0.36, 0.43], max: [0.14, 0.36, 0.78]}
        - {link: body, min: [-0.14, -0.36, 0.83], max: [0.14, 0.36, 1.16]}
    parts:
      - {shape: box, size: [0.35, 0.02, 1.2], at: [0, 0.39, 0.6], color: lightwood}
      - {shape: box, size: [0.35, 0.02, 1.2], at: [0, -0.39, 0.6], color: lightwood}
      - {shape: box, size: [0.02, 0.8, 1.2], at: [-0.165, 0, 0.6], color: lightwood}
      - {shape: box, size: [0.35, 0.76, 0.03], at: [0, 0, 0.055], color: lightwood}
      - {shape: box, size: [0.35, 0.76, 0.03], at: [0, 0, 0.415], color: lightwood}
      - {shape: box, size: [0.35, 0.76, 0.03], at: [0, 0, 0.815], color: lightwood}
      - {shape: box, size: [0.35, 0.8, 0.03], at: [0, 0, 1.185], color: lightwood}
  Sofa:
    kind: furniture
    rooms: [LivingRoom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [Book, Box, CellPhone, Cloth, CreditCard, KeyChain, Laptop, Newspaper, Pillow, RemoteControl]
      zones: [{link: body, min: [-0.2, -0.8, 0.48], max: [0.35, 0.8, 0.9]}]
    parts:
      - {shape: box, size: [0.9, 2.0, 0.3], at: [0, 0, 0.2], color: fabric}
      - {shape: box, size: [0.6, 0.82, 0.14], at: [0.11, -0.41, 0.41], color: fabric}
      - {shape: box, size: [0.6, 0.82, 0.14], at: [0.11, 0.41, 0.41], color: fabric}
      - {shape: box, size: [0.25, 2.0, 0.5], at: [-0.325, 0, 0.6], color: navy}
      - {shape: box, size: [0.9, 0.18, 0.3], at: [0, 0.91, 0.5], color: navy}
      - {shape: box, size: [0.9, 0.18, 0.3], at: [0, -0.91, 0.5], color: navy}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [0.38, 0.9, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [0.38, -0.9, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [-0.38, 0.9, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [-0.38, -0.9, 0.025], color: black}
  ArmChair:
    kind: furniture
    rooms: [LivingRoom, Bedroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [Book, Box, CellPhone, Cloth, CreditCard, KeyChain, Laptop, Newspaper, Pillow, RemoteControl]
      zones: [{link: body, min: [-0.15, -0.22, 0.48], max: [0.35, 0.22, 0.9]}]
    parts:
      - {shape: box, size: [0.85, 0.85, 0.3], at: [0, 0, 0.2], color: beige}
      - {shape: box, size: [0.58, 0.5, 0.14], at: [0.1, 0, 0.41], color: beige}
      - {shape: box, size: [0.24, 0.85, 0.55], at: [-0.305, 0, 0.625], color: brown}
      - {shape: box, size: [0.85, 0.16, 0.3], at: [0, 0.345, 0.5], color: brown}
      - {shape: box, size: [0.85, 0.16, 0.3], at: [0, -0.345, 0.5], color: brown}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [0.38, 0.38, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [0.38, -0.38, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [-0.38, 0.38, 0.025], color: black}
      - {shape: box, size: [0.06, 0.06, 0.05], at: [-0.38, -0.38, 0.025], color: black}
  Bed:
    kind: furniture
    rooms: [Bedroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [Book, CellPhone, Laptop, Newspaper, Pillow, RemoteControl, Cloth]
      zones: [{link: body, min: [-0.6, -0.65, 0.56], max: [0.9, 0.65, 1.0]}]
    parts:
      - {shape: box, size: [2.0, 1.5, 0.3], at: [0, 0, 0.2], color: darkwood}
      - {shape: box, size: [1.95, 1.45, 0.22], at: [0.01, 0, 0.45], color: linen}
      - {shape: box, size: [1.3, 1.47, 0.03], at: [0.33, 0, 0.57], color: blue, collide: false}
      - {shape: box, size: [0.06, 1.5, 1.0], at: [-0.98, 0, 0.5], color: darkwood}
      - {shape: box, size: [0.08, 0.08, 0.05], at: [0.94, 0.7, 0.025], color: darkwood}
      - {shape: box, size: [0.08, 0.08, 0.05], at: [0.94, -0.7, 0.025], color: darkwood}
      - {shape: box, size: [0.08, 0.08, 0.05], at: [-0.9, 0.7, 0.025], color: darkwood}
      - {shape: box, size: [0.08, 0.08, 0.05], at: [-0.9, -0.7, 0.025], color: darkwood}
      - {shape: sphere, size: [0.18, 0.3, 0.05], at: [-0.75, 0.35, 0.6], color: white, collide: false}
      - {shape: sphere, size: [0.18, 0.3, 0.05], at: [-0.75, -0.35, 0.6], color: white, collide: false}
  Ottoman:
    kind: furniture
    rooms: [LivingRoom, Bedroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [Book, Box, CellPhone, Cloth, CreditCard, KeyChain, Laptop, Newspaper, Pillow, RemoteControl]
      zones: [{link: body, min: [-0.18, -0.18, 0.42], max: [0.18, 0.18, 0.85]}]
    parts:
      - {shape: cylinder, size: [0.27, 0.36], at: [0, 0, 0.22], color: purple}
      - {shape: cylinder, size: [0.26, 0.04], at: [0, 0, 0.02], color: black}
      - {shape: torus, size: [0.25, 0.025], at: [0, 0, 0.4], color: purple, collide: false}
      - {shape: cylinder, size: [0.25, 0.02], at: [0, 0, 0.41], color: purple}
  TVStand:
    kind: furniture
    rooms: [LivingRoom, Bedroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [TissueBox, Book, RemoteControl, Vase, Statue, CD, Candle]
      zones: [{link: body, min: [-0.18, 0.32, 0.52], max: [0.18, 0.66, 0.9]}, {link: body, min: [-0.18, -0.66, 0.52], max: [0.18, -0.32, 0.9]}]
    parts:
      - {shape: box, size: [0.45, 1.4, 0.46], at: [0, 0, 0.27], color: charcoal}
      - {shape: box, size: [0.46, 1.42, 0.04], at: [0, 0, 0.5], color: darkwood}
      - {shape: box, size: [0.4, 1.3, 0.04], at: [0, 0, 0.02], color: black}
      - {shape: box, size: [0.2, 0.3, 0.02], at: [-0.02, 0, 0.53], color: black}
      - {shape: box, size: [0.04, 0.06, 0.2], at: [-0.02, 0, 0.64], color: black}
      - {shape: box, size: [0.05, 1.0, 0.6], at: [-0.02, 0, 1.04], color: black}
      - {shape: box, size: [0.002, 0.94, 0.55], at: [0.006, 0, 1.04], color: screen, collide: false}
      - {shape: box, size: [0.005, 0.6, 0.1], at: [0.228, 0, 0.3], color: grey, collide: false}
  GarbageCan:
    kind: furniture
    rooms: [Kitchen, LivingRoom, Bedroom, Bathroom]
    affordances: [receptacle]
    receptacle:
      type: container
      holds: [Apple, AppleSliced, Bread, BreadSliced, CD, Cloth, DishSponge, Egg, EggSliced, Lettuce, LettuceSliced, Newspaper, Pen, Pencil, Potato, PotatoSliced, SoapBar, SprayBottle, TissueBox, ToiletPaper, Tomato, TomatoSliced, WineBottle]
      zones: [{link: body, min: [-0.1, -0.1, 0.012], max: [0.1, 0.1, 0.38]}]
    parts:
      - {shape: revolve, size: [0.012], hollow: true, color: steel, profile: [[0.13, 0.0], [0.15, 0.2], [0.16, 0.4]]}
      - {shape: torus, size: [0.16, 0.01], at: [0, 0, 0.4], color: charcoal, collide: false}

  # ------------------------------------------------------------------ fixtures with basins
  SinkBasin:
    kind: furniture
    rooms: [Kitchen, Bathroom]
    affordances: [receptacle]
    receptacle:
      type: container
      holds: [Apple, AppleSliced, Bowl, ButterKnife, Cloth, Cup, DishSponge, Egg, EggSliced, Fork, Kettle, Knife, Lettuce, LettuceSliced, Mug, Pan, Plate, Pot, Potato, PotatoSliced, SoapBar, Spatula, Spoon, Tomato, TomatoSliced]
      zones: [{link: body, min: [-0.16, -0.26, 0.7], max: [0.16, 0.26, 0.92]}]
    parts:
      - {shape: box, size: [0.55, 0.8, 0.68], at: [-0.02, 0, 0.34], color: offwhite}
      - {shape: box, size: [0.6, 0.09, 0.04], at: [0, 0.355, 0.88], color: granite}
      - {shape: box, size: [0.6, 0.09, 0.04], at: [0, -0.355, 0.88], color: granite}
      - {shape: box, size: [0.07, 0.62, 0.04], at: [0.265, 0, 0.88], color: granite}
      - {shape: box, size: [0.19, 0.62, 0.04], at: [-0.205, 0, 0.88], color: granite}
      - {shape: box, size: [0.36, 0.6, 0.02], at: [0.05, 0, 0.69], color: steel}
      - {shape: box, size: [0.02, 0.6, 0.2], at: [0.22, 0, 0.79], color: steel}
      - {shape: box, size: [0.02, 0.6, 0.2], at: [-0.12, 0, 0.79], color: steel}
      - {shape: box, size: [0.34, 0.02, 0.2], at: [0.05, 0.29, 0.79], color: steel}
      - {shape: box, size: [0.34, 0.02, 0.2], at: [0.05, -0.29, 0.79], color: steel}
      - {shape: cylinder, size: [0.02, 0.003], at: [0.05, 0, 0.701], color: black, collide: false}
  Faucet:
    kind: appliance
    rooms: [Kitchen, Bathroom]
    affordances: [toggleable]
    parts:
      - {shape: box, size: [0.22, 0.1, 0.01], at: [0.07, 0, 0.005], color: chrome}
      - {shape: cylinder, size: [0.025, 0.03], at: [0, 0, 0.015], color: chrome}
      - {shape: cylinder, size: [0.012, 0.26], at: [0, 0, 0.16], color: chrome}
      - {shape: cylinder, size: [0.012, 0.16], at: [0.075, 0, 0.29], rpy: [0, 90, 0], color: chrome}
      - {shape: cylinder, size: [0.013, 0.04], at: [0.15, 0, 0.27], color: chrome}
      - {shape: box, size: [0.02, 0.08, 0.012], at: [0.0, 0.05, 0.07], color: chrome}
      - {shape: cylinder, size: [0.006, 0.12], at: [0.15, 0, 0.19], color: glass, role: water, collide: false}
  BathtubBasin:
    kind: furniture
    rooms: [Bathroom]
    affordances: [receptacle]
    receptacle:
      type: container
      holds: [Cloth, DishSponge, SoapBar, Towel]
      zones: [{link: body, min: [-0.25, -0.65, 0.1], max: [0.25, 0.65, 0.55]}]
    parts:
      - {shape: box, size: [0.75, 1.6, 0.1], at: [0, 0, 0.05], color: white}
      - {shape: box, size: [0.08, 1.6, 0.5], at: [0.335, 0, 0.3], color: white}
      - {shape: box, size: [0.08, 1.6, 0.5], at: [-0.335, 0, 0.3], color: white}
      - {shape: box, size: [0.59, 0.08, 0.5], at: [0, 0.76, 0.3], color: white}
      - {shape: box, size: [0.59, 0.08, 0.5], at: [0, -0.76, 0.3], color: white}
      - {shape: box, size: [0.59, 1.44, 0.01], at: [0, 0, 0.105], color: marble, collide: false}
      - {shape: cylinder, size: [0.015, 0.12], at: [-0.3, 0.7, 0.58], color: chrome, collide: false}
  Toilet:
    kind: furniture
    rooms: [Bathroom]
    affordances: [receptacle]
    receptacle:
      type: surface
      holds: [Candle, Cloth, DishSponge, Newspaper, SoapBar, SprayBottle, TissueBox, ToiletPaper]
      zones: [{link: body, min: [-0.33, -0.2, 0.815], max: [-0.19, 0.2, 1.1]}]
    parts:
      - {shape: revolve, size: [0.02], hollow: true, color: white, profile: [[0.12, 0.0], [0.14, 0.2], [0.19, 0.4]], at: [0.05, 0, 0]}
      - {shape: torus, size: [0.18, 0.02], at: [0.05, 0, 0.41], color: white, collide: false}
      - {shape: box, size: [0.18, 0.45, 0.4], at: [-0.26, 0, 0.6], color: white}
      - {shape: box, size: [0.2, 0.47, 0.03], at: [-0.26, 0, 0.8], color: white}
      - {shape: box, size: [0.02, 0.06, 0.015], at: [-0.16, 0.15, 0.75], color: chrome, collide: false}
      - {shape: box, size: [0.14, 0.3, 0.42], at: [-0.2, 0, 0.21], color: white}

  # ------------------------------------------------------------------ appliances
  StoveBurner:
    kind: appliance
    rooms: [Kitchen]
    affordances: [receptacle, toggleable, canChangeTempToHot]
    receptacle:
      type: surface
      holds: [Kettle, Pan, Pot]
      zones: [{link: body, min: [-0.12, -0.12, 0.925], max: [0.12, 0.12, 1.2]}]
    parts:
      - {shape: box, size: [0.6, 0.6, 0.88], at: [0, 0, 0.44], color: steel}
      - {shape: box, size: [0.6, 0.6, 0.04], at: [0, 0, 0.9], color: black}
      - {shape: box, size: [0.01, 0.5, 0.35], at: [0.3, 0, 0.45], color: glass, collide: false}
      - {shape: torus, size: [0.09, 0.008], at: [0, 0, 0.928], color: coil, role: bulb, collide: false}
      - {shape: torus, size: [0.05, 0.008], at: [0, 0, 0.928], color: coil, role: bulb, collide: false}
      - {shape: box, size: [0.26, 0.26, 0.005], at: [0, 0, 0.9225], color: charcoal}
      - {shape: cylinder, size: [0.02, 0.03], at: [0.31, 0.2, 0.8], rpy: [0, 90, 0], color: black, collide: false}
  Microwave:
    kind: appliance
    rooms: [Kitchen]
    affordances: [receptacle, openable, toggleable, canChangeTempToHot]
    receptacle:
      type: container
      holds: [Apple, AppleSliced, Bowl, Bread, BreadSliced, Cup, Egg, EggSliced, Mug, Plate, Potato, PotatoSliced, Tomato, TomatoSliced]
      zones: [{link: body, min: [-0.14, -0.17, 0.02], max: [0.14, 0.13, 0.26]}]
    links:
      body:
        parts:
          - {shape: box, size: [0.4, 0.54, 0.02], at: [0, 0, 0.01], color: charcoal}
          - {shape: box, size: [0.4, 0.54, 0.02], at: [0, 0, 0.3], color: charcoal}
          - {shape: box, size: [0.02, 0.54, 0.28], at: [-0.19, 0, 0.155], color: charcoal}
          - {shape: box, size: [0.38, 0.02, 0.28], at: [0.01, -0.26, 0.155], color: charcoal}
          - {shape: box, size: [0.38, 0.1, 0.28], at: [0.01, 0.22, 0.155], color: charcoal}
          - {shape: box, size: [0.004, 0.08, 0.2], at: [0.2, 0.22, 0.16], color: black, collide: false}
          - {shape: cylinder, size: [0.1, 0.008], at: [0, -0.02, 0.024], color: glass, collide: false}
          - {shape: sphere, size: [0.02], at: [-0.1, 0.15, 0.27], color: bulb, role: bulb, collide: false}
      door:
        parent: body
        joint: {type: revolute, axis: [0, 0, -1], origin: [0.2, -0.27, 0.0], limits: [0.0, 1.75]}
        parts:
          - {shape: box, size: [0.02, 0.44, 0.3], at: [0.01, 0.22, 0.155], color: black}
          - {shape: box, size: [0.004, 0.3, 0.2], at: [0.022, 0.2, 0.155], color: glass, collide: false}
          - {shape: box, size: [0.02, 0.02, 0.16], at: [0.03, 0.41, 0.155], color: chrome}
  Fridge:
    kind: appliance
    rooms: [Kitchen]
    affordances: [receptacle, openable, canChangeTempToCold]
    receptacle:
      type: container
      holds: [Apple, AppleSliced, Bowl, Bread, BreadSliced, Cup, Egg, EggSliced, Lettuce, LettuceSliced, Mug, Pan, Plate, Pot, Potato, PotatoSliced, Tomato, TomatoSliced, WineBottle]
      zones:
        - {link: body, min: [-0.25, -0.28, 0.05], max: [0.25, 0.28, 0.58]}
        - {link: body, min: [-0.25, -0.28, 0.61], max: [0.25, 0.28, 1.08]}
        - {link: body, min: [-0.25, -0.28, 1.11], max: [0.25, 0.28, 1.7]}
    links:
      body:
        parts:
          - {shape: box, size: [0.7, 0.7, 0.05], at: [0, 0, 0.025], color: white}
          - {shape: box, size: [0.7, 0.7, 0.04], at: [0, 0, 1.78], color: white}
          - {shape: box, size: [0.04, 0.7, 1.72], at: [-0.33, 0, 0.9], color: white}
          - {shape: box, size: [0.66, 0.04, 1.72], at: [0.02, 0.33, 0.9], color: white}
          - {shape: box, size: [0.66, 0.04, 1.72], at: [0.02, -0.33, 0.9], color: white}
          - {shape: box, size: [0.6, 0.62, 0.02], at: [-0.01, 0, 0.6], color: glass}
          - {shape: box, size: [0.6, 0.62, 0.02], at: [-0.01, 0, 1.1], color: glass}
          - {shape: sphere, size: [0.03], at: [-0.25, 0, 1.7], color: bulb, role: bulb, collide: false}
      door:
        parent: body
        joint: {type: revolute, axis: [0, 0, -1], origin: [0.35, -0.35, 0.0], limits: [0.0, 1.75]}
        parts:
          - {shape: box, size: [0.05, 0.7, 1.78], at: [0.025, 0.35, 0.9], color: white}
          - {shape: box, size: [0.03, 0.03, 0.5], at: [0.07, 0.64, 1.05], color: chrome}
          - {shape: box, size: [0.003, 0.7, 0.01], at: [0.051, 0.35, 1.25], color: grey, collide: false}
  Cabinet:
    kind: appliance
    rooms: [Kitchen, Bathroom, LivingRoom, Bedroom]
    affordances: [receptacle, openable]
    receptacle:
      type: container
      holds: [Book, Bowl, Box, Candle, CD, Cloth, Cup, DishSponge, Kettle, Mug, Newspaper, Pan, PepperShaker, Plate, Pot, SaltShaker, SoapBar, SprayBottle, TissueBox, ToiletPaper, Vase, WineBottle, Towel]
      zones:
        - {link: body, min: [0.01, -0.25, 0.08], max: [0.2, 0.25, 0.78]}
        - {link: body, min: [-0.2, -0.25, 0.45], max: [-0.01, 0.25, 0.78]}
    links:
      body:
        parts:
          - {shape: box, size: [0.5, 0.6, 0.08], at: [0, 0, 0.04], color: lightwood}
          - {shape: box, size: [0.5, 0.6, 0.03], at: [0, 0, 0.815], color: lightwood}
          - {shape: box, size: [0.03, 0.6, 0.8], at: [-0.235, 0, 0.42], color: lightwood}
          - {shape: box, size: [0.47, 0.03, 0.8], at: [0.015, 0.285, 0.42], color: lightwood}
          - {shape: box, size: [0.47, 0.03, 0.8], at: [0.015, -0.285, 0.42], color: lightwood}
          - {shape: box, size: [0.22, 0.54, 0.02], at: [-0.11, 0, 0.44], color: lightwood}
      door:
        parent: body
        joint: {type: revolute, axis: [0, 0, -1], origin: [0.25, -0.3, 0.0], limits: [0.0, 1.75]}
        parts:
          - {shape: box, size: [0.02, 0.6, 0.74], at: [0.01, 0.3, 0.45], color: wood}
          - {shape: box, size: [0.02, 0.02, 0.14], at: [0.03, 0.54, 0.6], color: chrome}
  Drawer:
    kind: appliance
    rooms: [Kitchen, Bedroom, Bathroom, LivingRoom]
    affordances: [receptacle, openable]
    receptacle:
      type: container
      holds: [Book, ButterKnife, Candle, CD, CellPhone, Cloth, CreditCard, DishSponge, Fork, KeyChain, Knife, Newspaper, Pen, Pencil, PepperShaker, RemoteControl, SaltShaker, SoapBar, Spatula, Spoon, SprayBottle, TissueBox, ToiletPaper, Watch, Towel]
      zones: [{link: drawer, min: [-0.18, -0.18, 0.4475], max: [0.18, 0.18, 0.6]}]
    links:
      body:
        parts:
          - {shape: box, size: [0.5, 0.5, 0.02], at: [0, 0, 0.01], color: white}
          - {shape: box, size: [0.5, 0.5, 0.02], at: [0, 0, 0.69], color: white}
          - {shape: box, size: [0.02, 0.5, 0.7], at: [-0.24, 0, 0.35], color: white}
          - {shape: box, size: [0.48, 0.02, 0.7], at: [0.01, 0.24, 0.35], color: white}
          - {shape: box, size: [0.48, 0.02, 0.7], at: [0.01, -0.24, 0.35], color: white}
          - {shape: box, size: [0.02, 0.46, 0.38], at: [0.24, 0, 0.21], color: lightwood}
          - {shape: box, size: [0.46, 0.46, 0.02], at: [0, 0, 0.4], color: white}
      drawer:
        parent: body
        joint: {type: prismatic, axis: [1, 0, 0], origin: [0.0, 0.0, 0.0], limits: [0.0, 0.35]}
        parts:
          - {shape: box, size: [0.42, 0.42, 0.015], at: [0.0, 0, 0.44], color: lightwood}
          - {shape: box, size: [0.015, 0.42, 0.16], at: [-0.2, 0, 0.52], color: lightwood}
          - {shape: box, size: [0.4, 0.015, 0.16], at: [0.0, 0.2, 0.52], color: lightwood}
          - {shape: box, size: [0.4, 0.015, 0.16], at: [0.0, -0.2, 0.52], color: lightwood}
          - {shape: box, size: [0.02, 0.46, 0.26], at: [0.24, 0, 0.54], color: wood}
          - {shape: box, size: [0.02, 0.14, 0.02], at: [0.26, 0, 0.58], color: chrome}
  CoffeeMachine:
    kind: appliance
    rooms: [Kitchen]
    affordances: [receptacle, toggleable]
    receptacle:
      type: surface
      holds: [Mug]
      zones: [{link: body, min: [0.02, -0.06, 0.03], max: [0.14, 0.06, 0.2]}]
    parts:
      - {shape: box, size: [0.32, 0.26, 0.03], at: [0, 0, 0.015], color: black}
      - {shape: box, size: [0.14, 0.26, 0.4], at: [-0.09, 0, 0.2], color: charcoal}
      - {shape: box, size: [0.3, 0.26, 0.1], at: [0.0, 0, 0.36], color: charcoal}
      - {shape: cylinder, size: [0.02, 0.04], at: [0.08, 0, 0.29], color: chrome}
      - {shape: cylinder, size: [0.008, 0.004], at: [0.15, 0.08, 0.36], rpy: [0, 90, 0], color: red, role: bulb, collide: false}
  Toaster:
    kind: appliance
    rooms: [Kitchen]
    affordances: [receptacle, toggleable, canChangeTempToHot]
    receptacle:
      type: container
      holds: [BreadSliced]
      zones: [{link: body, min: [-0.02, -0.08, 0.03], max: [0.02, 0.08, 0.22]}]
    parts:
      - {shape: box, size: [0.2, 0.3, 0.03], at: [0, 0, 0.015], color: chrome}
      - {shape: box, size: [0.2, 0.03, 0.19], at: [0, 0.135, 0.095], color: chrome}
      - {shape: box, size: [0.2, 0.03, 0.19], at: [0, -0.135, 0.095], color: chrome}
      - {shape: box, size: [0.07, 0.24, 0.19], at: [0.065, 0, 0.095], color: chrome}
      - {shape: box, size: [0.07, 0.24, 0.19], at: [-0.065, 0, 0.095], color: chrome}
      - {shape: box, size: [0.02, 0.03, 0.015], at: [0.11, 0.0, 0.15], color: black, collide: false}
      - {shape: box, size: [0.03, 0.24, 0.01], at: [0, 0, 0.06], color: coil, role: bulb, collide: false}
  DeskLamp:
    kind: appliance
    rooms: [LivingRoom, Bedroom]
    affordances: [toggleable]
    alfred: [Toggleable]
    light: {link: body, at: [0.06, 0, 0.3]}
    parts:
      - {shape: cylinder, size: [0.08, 0.02], at: [0, 0, 0.01], color: black}
      - {shape: cylinder, size: [0.008, 0.3], at: [0, 0, 0.16], color: chrome}
      - {shape: revolve, size: [0.004], hollow: true, color: shade, open_ends: true, profile: [[0.12, 0.0], [0.1, 0.06], [0.07, 0.13]], at: [0, 0, 0.26]}
      - {shape: sphere, size: [0.03], at: [0, 0, 0.33], color: bulb, role: bulb, collide: false}
  FloorLamp:
    kind: appliance
    rooms: [LivingRoom, Bedroom]
    affordances: [toggleable]
    alfred: [Toggleable]
    light: {link: body, at: [0, 0, 1.45]}
    parts:
      - {shape: cylinder, size: [0.16, 0.03], at: [0, 0, 0.015], color: black}
      - {shape: cylinder, size: [0.012, 1.4], at: [0, 0, 0.72], color: chrome}
      - {shape: revolve, size: [0.004], hollow: true, color: shade, open_ends: true, profile: [[0.22, 0.0], [0.19, 0.14], [0.15, 0.28]], at: [0, 0, 1.32]}
      - {shape: sphere, size: [0.04], at: [0, 0, 1.45], color: bulb, role: bulb, collide: false}
