# A quadruped 'crab' written as a user would (not a bundled example): two diagonal leg pairs; pair 1
# (contact g1) yaws the body while it drives forward, pair 2 (g2) steps sideways; a pair lifts when
# its level h_i leaves 0. Used by tests/test_refine_warm_start_bounds.py.
name: crab
description: quadruped trot, two diagonal pairs; pair 1 yaws the body, pair 2 steps sideways
parameters: {a: 0.3, c: 0.5}
states: [x, y, th, p1, p2, h1, h2]
inputs: [u1, u2, w1, w2]
contacts:
  g1: {level: h1, label: "pair 1 down"}
  g2: {level: h2, label: "pair 2 down"}
strata:
  S12:
    contacts: [g1, g2]
    dynamics:
      x: cos(th)*u1 - c*sin(th)*u2
      y: sin(th)*u1 + c*cos(th)*u2
      th: a*u1
      p1: u1
      p2: u2
  S1:
    contacts: [g1]
    dynamics:
      x: cos(th)*u1
      y: sin(th)*u1
      th: a*u1
      p1: u1
      p2: u2
      h2: w2
  S2:
    contacts: [g2]
    dynamics:
      x: -c*sin(th)*u2
      y: c*cos(th)*u2
      p1: u1
      p2: u2
      h1: w1
  S0:
    contacts: []
    dynamics:
      p1: u1
      p2: u2
      h1: w1
      h2: w2
limits:
  velocity: {u1: 0.5, u2: 0.5, w1: 0.5, w2: 0.5}
  acceleration: {u1: 1.0, u2: 1.0, w1: 2.0, w2: 2.0}
