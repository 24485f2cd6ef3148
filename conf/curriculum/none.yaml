defaults: [default]
length_bound: false
weighting: false
