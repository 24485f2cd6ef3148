defaults: [default]
length_bound: false
