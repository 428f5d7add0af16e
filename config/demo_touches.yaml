# The demo's touch scenarios (skin_reflex demo): which units a hand touches, which unit's
# motion along its own normal is measured, and the proximity psi to use (per unit id;
# units not named keep 0.4).
- {name: unit 11 alone (evade), touch: [11], measure: 11}
- {name: units 11-14 together (stronger), touch: [11, 12, 13, 14], measure: 11}
- {name: units 10 and 11 together (nearly cancel), touch: [10, 11], measure: 11}
- {name: unit 4 inverted (follow me), touch: [4], measure: 4, psi: {4: -0.4}}
