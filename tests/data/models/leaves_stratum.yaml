# Stratum S1 claims contact c1 (h1 = 0) but its input u3 changes h1: the dynamics leave the stratum.
name: leaves_stratum
states: [x, h1]
inputs: [u1, u3]
contacts: {c1: h1}
strata:
  S1:
    contacts: [c1]
    dynamics: {x: u1, h1: u3}
  S0:
    contacts: []
    dynamics: {h1: u3}
