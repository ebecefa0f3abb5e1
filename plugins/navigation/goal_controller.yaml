# navflow fuzzy goal controller (default rule table; layout: plugins/fuzzy/mamdani.py docstring).
# Inputs: heading_error (rad, goal bearing minus robot heading, left positive), distance (m).
# Outputs are fractions: v of max_v in [0, 1], omega of max_omega in [-1, 1] (left positive),
# so one table serves every robot profile. Swap it with the `goal_controller` parameter.
name: goal_controller
description: >-
  Mamdani goal seeking (heading error x goal distance -> v, omega); stands in for the fuzzy
  controller of Tsalatsanis 2007 ref. [18], which the paper does not give (spec atrv.md).
inputs:
  heading_error:
    universe: [-3.141592653589793, 3.141592653589793]
    terms:
      NB: {shape: trap, points: [-3.141592653589793, -3.141592653589793, -1.2, -0.5]}
      NS: {shape: tri, points: [-1.2, -0.5, 0.0]}
      Z:  {shape: tri, points: [-0.5, 0.0, 0.5]}
      PS: {shape: tri, points: [0.0, 0.5, 1.2]}
      PB: {shape: trap, points: [0.5, 1.2, 3.141592653589793, 3.141592653589793]}
  distance:
    universe: [0.0, 5.0]
    terms:
      near: {shape: trap, points: [0.0, 0.0, 0.3, 1.0]}
      mid:  {shape: tri, points: [0.3, 1.0, 2.0]}
      far:  {shape: trap, points: [1.0, 2.0, 5.0, 5.0]}
outputs:
  v:
    universe: [0.0, 1.0]
    resolution: 1001
    default: 0.0
    terms:
      zero: {shape: tri, points: [0.0, 0.0, 0.2]}
      slow: {shape: tri, points: [0.1, 0.3, 0.5]}
      mid:  {shape: tri, points: [0.4, 0.6, 0.8]}
      fast: {shape: tri, points: [0.7, 1.0, 1.0]}
  omega:
    universe: [-1.0, 1.0]
    resolution: 1001
    default: 0.0
    terms:
      NB: {shape: tri, points: [-1.0, -1.0, -0.5]}
      NS: {shape: tri, points: [-0.8, -0.4, 0.0]}
      Z:  {shape: tri, points: [-0.2, 0.0, 0.2]}
      PS: {shape: tri, points: [0.0, 0.4, 0.8]}
      PB: {shape: tri, points: [0.5, 1.0, 1.0]}
rules:
  - {if: {heading_error: NB, distance: near}, then: {v: zero, omega: NB}}
  - {if: {heading_error: NB, distance: mid},  then: {v: zero, omega: NB}}
  - {if: {heading_error: NB, distance: far},  then: {v: zero, omega: NB}}
  - {if: {heading_error: NS, distance: near}, then: {v: slow, omega: NS}}
  - {if: {heading_error: NS, distance: mid},  then: {v: slow, omega: NS}}
  - {if: {heading_error: NS, distance: far},  then: {v: mid,  omega: NS}}
  - {if: {heading_error: Z,  distance: near}, then: {v: slow, omega: Z}}
  - {if: {heading_error: Z,  distance: mid},  then: {v: mid,  omega: Z}}
  - {if: {heading_error: Z,  distance: far},  then: {v: fast, omega: Z}}
  - {if: {heading_error: PS, distance: near}, then: {v: slow, omega: PS}}
  - {if: {heading_error: PS, distance: mid},  then: {v: slow, omega: PS}}
  - {if: {heading_error: PS, distance: far},  then: {v: mid,  omega: PS}}
  - {if: {heading_error: PB, distance: near}, then: {v: zero, omega: PB}}
  - {if: {heading_error: PB, distance: mid},  then: {v: zero, omega: PB}}
  - {if: {heading_error: PB, distance: far},  then: {v: zero, omega: PB}}
