defaults: [default]
weighting: false
